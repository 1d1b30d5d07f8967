"""Work that runs in the worker processes: analysis, severity, template simulations, reference simulations.

Each function here is a top-level function with plain arguments so that it
can be sent to a :class:`concurrent.futures.ProcessPoolExecutor`; the results
are plain dicts and arrays. The worker processes open their own database
engine (read-mostly: the template index, and the progress and cancellation of
their job) and their own template cache, so a warm bank is parsed once per
process and kept in memory.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from model.errors import InputError

_STATE: dict[str, Any] = {}

#: Progress is written to the database at most this often [s].
PROGRESS_INTERVAL_S = 0.5


class Cancelled(Exception):
    """The job was cancelled while it ran."""


def init_worker(
    database_url: str, data_dir: str, blob_url: str | None = None, s3_endpoint_url: str | None = None
) -> None:
    """Process initialiser: settings of this worker (the engine is opened on first use); the blob store of
    ``PLANETSCOPE_BLOB_URL`` (None: the data directory) holds records, simulation outputs and banks."""
    from app.persistence.blobs import open_blob_store

    _STATE.clear()
    _STATE["database_url"] = database_url
    _STATE["data_dir"] = Path(data_dir)
    _STATE["blobs"] = open_blob_store(blob_url, data_dir, s3_endpoint_url)
    exit_with_parent()
    one_blas_thread()
    # below the server process: with every core simulating, the event loop (health checks, reads) still runs
    # first (docs/reliability.md, "Health under load")
    try:
        os.nice(WORKER_NICENESS)
    except OSError:
        pass
    keep_heap_pages()
    # warm before the first task: a worker started in place of a terminated one (a cancelled or timed-out
    # task) would otherwise make the next diagnosis pay the imports and the kernel load (seconds)
    import model.diagnosis.chain  # noqa: F401

    warm_up()


def one_blas_thread() -> None:
    """A worker is single-threaded: BLAS threads would only fight the other workers for the cores. numpy (and its
    OpenBLAS) is loaded before this initialiser runs, so the library's thread count is set on it
    (threadpoolctl), and the environment for an OpenMP library loaded later."""
    from threadpoolctl import threadpool_limits

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    threadpool_limits(limits=1)


#: Linux prctl option: the signal this process gets when the thread that started it exits (<linux/prctl.h>)
_PR_SET_PDEATHSIG = 1


def exit_with_parent(poll_s: float = 1.0, use_prctl: bool = True) -> str:
    """Make this worker end when the process that started it dies, even by SIGKILL or the OOM killer (a worker
    holds about 250 MB; orphans would hold it for ever). How: ``"prctl"`` or ``"watchdog"``.

    On Linux, ``prctl(PR_SET_PDEATHSIG, SIGKILL)``: the kernel kills the worker when its parent goes, even in
    the middle of compiled code that never returns to the interpreter. Elsewhere (or if prctl fails), a daemon
    thread (``use_prctl=False`` forces it) checks every ``poll_s`` [s] whether the parent is still the one it
    started with, and exits the process when it is not. The parent may already be gone by the time this runs:
    checked after arming.
    """
    import multiprocessing
    import signal
    import threading

    parent = multiprocessing.parent_process()
    parent_pid = parent.pid if parent is not None and parent.pid else os.getppid()
    how = "watchdog"
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        if use_prctl and libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0:
            how = "prctl"
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent_pid:  # the parent died before the death signal was armed
        os._exit(1)
    if how == "watchdog":

        def watch() -> None:
            while True:
                time.sleep(poll_s)
                if os.getppid() != parent_pid:
                    os._exit(1)

        threading.Thread(target=watch, name="parent-watchdog", daemon=True).start()
    return how


#: how much lower than the server the worker processes run (os.nice)
WORKER_NICENESS = 10

#: glibc mallopt parameters (malloc.h)
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3


def keep_heap_pages(mmap_threshold: int = 64 * 2**20, trim_threshold: int = 128 * 2**20) -> bool:
    """Serve the analysis's 1–3 MB temporaries from the heap instead of fresh mmaps.

    By default glibc maps each large array anew and unmaps it when freed, so
    every analysis pays the page faults of its first touches. On this VM a
    warm diagnosis took 20.8 → 18.4 ms (median of 20, measured). Raising the
    thresholds keeps up to ``trim_threshold`` bytes of freed heap per worker.
    A no-op where the C library is not glibc.
    """
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    return bool(mallopt(_M_MMAP_THRESHOLD, mmap_threshold)) and bool(mallopt(_M_TRIM_THRESHOLD, trim_threshold))


def _sessionmaker() -> Any:
    if "sessionmaker" not in _STATE:
        from app.persistence.db import make_engine
        from app.persistence.sessions import make_sessionmaker

        _STATE["sessionmaker"] = make_sessionmaker(make_engine(_STATE["database_url"]))
    return _STATE["sessionmaker"]


def _blobs() -> Any:
    if "blobs" not in _STATE:  # called outside a pool worker (tests, the CLI): the data directory
        from app.persistence.blobs import LocalBlobStore

        _STATE["blobs"] = LocalBlobStore(_STATE["data_dir"])
    return _STATE["blobs"]


def _cache() -> Any:
    if "cache" not in _STATE:
        from app.persistence.blobs import template_cache

        _STATE["cache"] = template_cache(_blobs())
    return _STATE["cache"]


def warm_up() -> float:
    """Import the model and load the compiled kernels (numba's on-disk cache: the simulator's right-hand side and
    the causes' likelihood) before the first request [s]."""
    started = time.perf_counter()
    import numpy as np

    from model.diagnosis.causes import rice_log_likelihood
    from model.physics.simulation import simulate

    simulate("paper-2mw", speed_rpm=12.0, fs_hz=2048.0, duration_s=0.05, settle_s=0.0)
    rice_log_likelihood(np.ones(1), np.ones((1, 1)), np.ones(1), 0.2, 0.15)
    return time.perf_counter() - started


# ---------------------------------------------------------------- records
def load_record(sha256: str, meta: dict[str, Any]) -> Any:
    """The stored raw record ``sha256`` read with the metadata's format, channel, f_s and units."""
    from app.persistence.blobs import RecordStore
    from model.io.records import read_record

    data = RecordStore(_blobs(), "records/").get(sha256)
    return read_record(
        data,
        format=meta.get("format"),
        filename=meta.get("filename"),
        channel=meta.get("channel"),
        fs_hz=meta.get("fs_hz"),
        units=meta.get("units") or "m/s2",
        max_bytes=None,
    )


def gearbox_of(meta: dict[str, Any]) -> Any:
    from model.physics.parameters import resolve_gearbox

    return resolve_gearbox(meta["gearbox_resolved"])


def find_banks(spec: Any, speed_rpm: float, power_kw: float) -> list[tuple[Any, float]]:
    """The cached banks around a record's point for one bank spec, with their interpolation weights, through
    the database index (:func:`model.diagnosis.chain.bank_weights`); [] when none is cached.

    Candidates: the same gearbox (by its physics' hash), f_s, degrees and versions, at the grid points
    next to the record's speed and power (:func:`model.diagnosis.chain.neighbour_grid_points`). An index
    row whose file is gone is ignored.
    """
    from sqlalchemy import select

    from app.persistence.db import TemplateSetRow
    from model.diagnosis.analysis import ANALYSIS_VERSION
    from model.diagnosis.chain import bank_weights, neighbour_grid_points
    from model.diagnosis.templates import degrees_key, gearbox_hash
    from model.version import MODEL_VERSION

    points = neighbour_grid_points(spec.gearbox, speed_rpm, power_kw)
    speeds = [s for s, _ in points]
    powers = [p for _, p in points]
    with _sessionmaker()() as session:
        rows = session.scalars(
            select(TemplateSetRow).where(
                TemplateSetRow.gearbox_hash == gearbox_hash(spec.gearbox),
                TemplateSetRow.fs_hz.between(spec.fs_hz * (1 - 1e-9), spec.fs_hz * (1 + 1e-9)),
                TemplateSetRow.speed_rpm.between(min(speeds) * (1 - 1e-9), max(speeds) * (1 + 1e-9)),
                TemplateSetRow.power_kw.between(min(powers) * (1 - 1e-9), max(powers) * (1 + 1e-9)),
                TemplateSetRow.degrees_key == degrees_key(spec.degrees),
                TemplateSetRow.model_version == MODEL_VERSION,
                TemplateSetRow.analysis_version == ANALYSIS_VERSION,
            )
        ).all()
    wanted = {(round(s, 6), round(p, 6)) for s, p in points}
    banks = []
    for row in rows:
        if (round(row.speed_rpm, 6), round(row.power_kw, 6)) not in wanted:
            continue
        bank = _cache().load(row.id)
        # the same physics (gearbox_hash leaves the name out: a renamed gearbox shares its banks)
        if bank is not None and gearbox_hash(bank.gearbox) == gearbox_hash(spec.gearbox):
            banks.append(bank)
    return bank_weights(banks, speed_rpm, power_kw, spec.gearbox.rated_power_w / 1e3)


def asset_baseline(
    asset_id: str, measured_at: str, diagnosis_id: str | None = None, judged_against: dict[str, Any] | None = None
) -> dict[str, Any] | None:
    """The baseline a record is judged against, as the severity takes it (``{"id", "classes", "history",
    "gearbox_hash"}``), with the history of its changes: the earlier diagnoses against the same baseline,
    measured before this record (days before it).

    A new diagnosis takes the asset's baseline. A re-analysis (``judged_against``: ``{"baseline_id"}`` of the
    outcome it replaces) takes the baseline that outcome was judged against, the asset's or a retired one
    (replaced or removed since), and none when it was judged alone: re-running a record under a newer model
    changes the model, not what the record is compared with. ``{"id", "missing": True}`` when that baseline
    is not stored any more (removed before retired baselines were kept)."""
    import datetime as dt

    from sqlalchemy import select

    from app.persistence import repository as repo
    from app.persistence.db import BaselineRow, DiagnosisRow

    with _sessionmaker()() as session:
        if judged_against is None:
            row = session.scalars(select(BaselineRow).where(BaselineRow.asset_id == asset_id)).first()
        elif judged_against.get("baseline_id") is None:
            return None
        else:
            row = repo.baseline_by_id(session, judged_against["baseline_id"])
            if row is None:
                return {"id": judged_against["baseline_id"], "missing": True}
        if row is None:
            return None
        now = dt.datetime.fromisoformat(measured_at)
        earlier = session.scalars(
            select(DiagnosisRow)
            .where(
                DiagnosisRow.asset_id == asset_id,
                DiagnosisRow.status == "done",
                DiagnosisRow.measured_at < now,
                DiagnosisRow.id != (diagnosis_id or ""),
                DiagnosisRow.superseded_by.is_(None),  # the asset's readings: a corrected diagnosis is not one
            )
            .order_by(DiagnosisRow.measured_at.desc())
            .limit(20)
        ).all()
    history = []
    for d in earlier:
        base = ((d.result or {}).get("severity") or {}).get("baseline") or {}
        if base.get("baseline_id") == row.id and base.get("covered"):
            history.append(
                {
                    "days": (d.measured_at - now).total_seconds() / 86400.0,
                    "degree_percent": base["change"]["degree_percent"],
                    "operating_class": base["operating_class"],
                }
            )
    return {
        "id": row.id,
        "classes": row.classes,
        "history": sorted(history, key=lambda h: h["days"]),
        "gearbox_hash": row.gearbox_hash,
    }


def baseline_set_aside(baseline: dict[str, Any], gearbox: Any) -> str | None:
    """Why the record cannot be judged against ``baseline`` (None when it can): a baseline applies only to
    records of the gearbox it was built for (its parameters' hash), whose fault lines k f_c (k ∤ N) and carrier
    are the same physics; another planet count has other lines altogether, another gearbox of the same count
    other asymmetries."""
    from model.diagnosis.templates import gearbox_hash

    if baseline.get("missing"):
        return (
            f"the baseline {baseline['id']} this diagnosis was judged against is not stored any more (removed "
            "before removed baselines were kept), so this record is judged alone"
        )
    mine = gearbox_hash(gearbox)
    if baseline["gearbox_hash"] != mine:
        return (
            f"the baseline {baseline['id']} was built for another gearbox (parameters {baseline['gearbox_hash'][:12]}) "
            f"than this record's ({mine[:12]}, {gearbox.gears.planets} planets); a baseline applies only to records "
            "of its own gearbox, so this record is judged alone"
        )
    return None


def _judged_alone(result: dict[str, Any], baseline_id: str, reason: str, gearbox: Any) -> None:
    """Put in ``result`` the comparison of a record its asset's baseline cannot judge: not covered, and why."""
    from model.diagnosis import baseline as bl

    op = result.get("operating_point") or {}
    speed, power = op.get("speed_rpm"), op.get("power_kw")
    operating_class = (
        bl.operating_class(speed, power, gearbox.rated_speed_rpm, gearbox.rated_power_w / 1e3)
        if speed is not None and power is not None
        else None
    )
    result["severity"]["baseline"] = {
        "baseline_id": baseline_id,
        "operating_class": operating_class,
        "covered": False,
        "change": None,
        "significant": False,
        "reason": reason,
    }
    evidence = result.get("evidence")
    if isinstance(evidence, list):
        evidence.append(f"Not compared with the asset's baseline: {reason}.")


def run_diagnosis(sha256: str, meta: dict[str, Any], context: dict[str, Any] | None = None) -> dict[str, Any]:
    """Analyse a stored record and, when its bank is cached, estimate the severity (against the asset's
    baseline when it has one: ``context`` names the diagnosis, its asset and measured_at).

    Returns ``{"status": "done", "result": ...}``, ``{"status": "needs_templates",
    "bank_key", "template": <template job params>}`` or ``{"status": "failed",
    "error": {"field", "message"}}`` for a record the analysis refuses.
    """
    from app.core.jsonutil import jsonable
    from model.diagnosis.analysis import DEFAULT_SPEED_UNCERTAINTY_PERCENT
    from model.diagnosis.chain import finish, prepare
    from model.diagnosis.severity import Thresholds

    try:
        record = load_record(sha256, meta)
        gearbox = gearbox_of(meta)
        prepared = prepare(
            record.samples,
            record.fs_hz,
            gearbox,
            speed_rpm=meta.get("speed_rpm"),
            power_kw=meta.get("power_kw"),
            band_hz=meta.get("envelope_band_rule") or "auto",
            speed_profile_rpm=record.speed_rpm,
            tacho=record.tacho,
            speed_uncertainty_percent=(
                meta["speed_uncertainty_percent"]
                if meta.get("speed_uncertainty_percent") is not None
                else DEFAULT_SPEED_UNCERTAINTY_PERCENT
            ),
            power_uncertainty_kw=meta.get("power_uncertainty_kw"),
        )
        request = prepared.bank
        banks = []
        for spec in request.specs:
            given = request.record_power_kw if request.power_given else None
            power = spec.power_kw if given is None else given
            parts = find_banks(spec, request.record_speed_rpm, power)
            if not parts:
                return {"status": "needs_templates", "bank_key": spec.key, "template": spec.to_params()}
            banks.append((power, parts))
        thresholds = Thresholds(meta.get("watch_percent", 20.0), meta.get("alarm_percent", 50.0)).validate()
        baseline = (
            asset_baseline(
                context["asset_id"],
                context["measured_at"],
                context.get("diagnosis_id"),
                context.get("judged_against"),
            )
            if context
            else None
        )
        set_aside = baseline_set_aside(baseline, gearbox) if baseline is not None else None
        diagnosis = finish(prepared, banks, thresholds, baseline=None if set_aside else baseline)
    except InputError as exc:
        return {"status": "failed", "error": {"field": exc.field, "message": exc.message}}
    result = jsonable(diagnosis.as_dict())
    if set_aside is not None and baseline is not None:
        _judged_alone(result, baseline["id"], set_aside, gearbox)
    return {"status": "done", "result": result, "template_set_id": diagnosis.bank.key}


def record_spectrum(
    sha256: str, meta: dict[str, Any], which: str, fmax_hz: float | None, max_points: int
) -> dict[str, Any]:
    """The amplitude spectrum (``which="spectrum"``) or envelope spectrum of a stored record, cut at ``fmax_hz``.

    The analysis is the diagnosis's (same speed, band and whole-turn cut); with more
    than ``max_points`` bins below ``fmax_hz`` the spectrum is reduced by taking the
    largest amplitude of each group of bins, so no line is lost from a plot.
    """
    from model.diagnosis.analysis import analyze

    record = load_record(sha256, meta)
    gearbox = gearbox_of(meta)
    analysis = analyze(
        record.samples,
        record.fs_hz,
        gearbox,
        speed_rpm=meta.get("speed_rpm_used"),
        band_hz=meta.get("envelope_band_rule") or "auto",
        power_kw=meta.get("power_kw"),
        speed_profile_rpm=record.speed_rpm,
        tacho=record.tacho,
    )
    freqs, amp = analysis.spectrum if which == "spectrum" else analysis.envelope
    if fmax_hz is not None:
        keep = freqs <= fmax_hz
        freqs, amp = freqs[keep], amp[keep]
    freqs, amp = reduce_spectrum(freqs, amp, max_points)
    return {"frequency_hz": freqs.astype(float), "amplitude": amp.astype(float)}


#: Bins of a simulation's stored spectrum and envelope: a 120 s record at 100 kHz has 6 M bins (467 MB of
#: JSON); 20 000, as for a diagnosis's spectra, keeps every line and answers in milliseconds.
SIMULATION_SPECTRUM_POINTS = 20000


def reduce_spectrum(freqs: np.ndarray, amp: np.ndarray, max_points: int) -> tuple[np.ndarray, np.ndarray]:
    """At most about ``max_points`` bins: the largest amplitude of each group of bins, so no line is lost."""
    if freqs.size > max_points:
        group = math.ceil(freqs.size / max_points)
        n = freqs.size // group * group
        idx = np.argmax(amp[:n].reshape(-1, group), axis=1) + np.arange(0, n, group)
        freqs, amp = freqs[idx], amp[idx]
    return freqs, amp


# ---------------------------------------------------------------- jobs with progress
class JobProgress:
    """Progress of one job written to its row (throttled); raises :class:`Cancelled` once the job is cancelled."""

    def __init__(self, job_id: str):
        self.job_id = job_id
        self._last = 0.0

    def __call__(self, fraction: float) -> None:
        now = time.monotonic()
        if now - self._last < PROGRESS_INTERVAL_S and fraction < 1.0:
            return
        self._last = now
        from sqlalchemy import update

        from app.persistence.db import JobRow

        with _sessionmaker()() as session:
            status = session.get(JobRow, self.job_id).status
            if status == "cancelled":
                raise Cancelled(self.job_id)
            session.execute(
                update(JobRow)
                .where(JobRow.id == self.job_id, JobRow.status == "running")
                .values(progress=float(min(max(fraction, 0.0), 0.99)))
            )
            session.commit()


def template_degree(args: tuple[Any, ...]) -> dict[str, Any]:
    """One degree of a template bank (see :func:`model.diagnosis.templates.template_features`)."""
    from app.core.jsonutil import jsonable
    from model.diagnosis.templates import template_features

    features: dict[str, Any] = jsonable(template_features(args))
    return features


def run_simulation(simulation_id: str, job_id: str, params: dict[str, Any]) -> dict[str, Any]:
    """A reference simulation: the signal to ``simulations/<id>.npy``, the result document to ``<id>.json``.

    Returns the summary, or ``{"cancelled": True}``.
    """
    from app.core.jsonutil import jsonable
    from model.diagnosis.analysis import analyze
    from model.physics.simulation import simulate

    progress = JobProgress(job_id)
    fault = params.get("fault") or {}
    faults = {int(fault.get("planet", 1)): float(fault.get("degree_percent", 0.0))}
    try:
        result = simulate(
            params["gearbox_resolved"],
            speed_rpm=params["speed_rpm"],
            power_kw=params.get("power_kw"),
            faults=faults,
            fs_hz=params["fs_hz"],
            duration_s=params["duration_s"],
            progress=progress,
        )
    except Cancelled:
        return {"cancelled": True}
    outputs = set(params.get("outputs") or ["spectrum"])
    doc: dict[str, Any] = {"summary": result.summary()}
    if outputs & {"spectrum", "envelope"}:
        from model.physics.parameters import resolve_gearbox

        box = resolve_gearbox(params["gearbox_resolved"])
        try:
            analysis = analyze(
                result.sensor_acceleration,
                result.fs_hz,
                box,
                speed_rpm=params["speed_rpm"],
                power_kw=params.get("power_kw"),
            )
            spectra = {"spectrum": analysis.spectrum, "envelope": analysis.envelope}
            doc["features"] = analysis.features
        except InputError:
            # too short for the line analysis (fewer than five turns): plain spectra
            from model.signal.spectra import amplitude_spectrum, envelope_spectrum

            spectra = {
                "spectrum": amplitude_spectrum(result.sensor_acceleration, result.fs_hz),
                "envelope": envelope_spectrum(result.sensor_acceleration, result.fs_hz),
            }
        fmax = params.get("fmax_hz")
        for name in ("spectrum", "envelope"):
            if name in outputs:
                freqs, amp = spectra[name]
                if fmax is not None:
                    keep = freqs <= fmax
                    freqs, amp = freqs[keep], amp[keep]
                # bounded like a diagnosis's spectra: at most SIMULATION_SPECTRUM_POINTS bins, the largest of
                # each group kept (no line is lost); the whole signal is the download
                freqs, amp = reduce_spectrum(freqs, amp, SIMULATION_SPECTRUM_POINTS)
                doc[name] = {"frequency_hz": freqs.tolist(), "amplitude": amp.tolist()}
        del spectra
    if "support_stiffness" in outputs:
        doc["support_stiffness"] = {
            "planet": list(range(1, len(result.static.support_stiffness) + 1)),
            "static_n_per_m": result.static.support_stiffness.tolist(),
            "mean_n_per_m": result.support_stiffness.tolist(),
        }
    # blobs before the row (the runner marks the simulation done when this returns); the document last, so
    # that a reader who finds it finds the signal files too
    blobs = _blobs()
    folder = "simulations"
    from model.io.writers import signal_bytes

    signal = result.sensor_acceleration
    fs = float(params["fs_hz"])
    blobs.put(f"{folder}/{simulation_id}.npy", signal_bytes(signal, fs, "npy"))
    # the downloads are files, made here in the worker: the server only streams them
    blobs.put(f"{folder}/{simulation_id}.csv", signal_bytes(signal, fs, "csv"))
    if fs == int(fs):
        blobs.put(f"{folder}/{simulation_id}.wav", signal_bytes(signal, fs, "wav"))
    blobs.put(f"{folder}/{simulation_id}.json", json.dumps(jsonable(doc), allow_nan=False).encode())
    summary: dict[str, Any] = jsonable(doc["summary"])
    return summary

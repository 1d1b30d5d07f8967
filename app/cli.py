"""The ``planetscope`` command line.

Subcommands: ``simulate`` (a reference record from the embedded joint model),
``analyze`` (spectra, envelope and the planetary line features of a record),
``diagnose`` (the looseness severity of a record against simulated templates),
``templates build`` (a template bank ahead of time), ``serve`` (the HTTP
service), ``worker`` (jobs from the shared queue), ``reanalyze`` (stored records under the current
model), ``correct`` (a stored record diagnosed again with corrected metadata), ``baseline
set|show|clear`` (an asset's own healthy baseline, in the service's database), ``keys
create|list|revoke`` (the service's API keys, in ``PLANETSCOPE_API_KEYS_FILE``).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from app.core.jsonutil import jsonable

OUTPUT_FORMATS = (".npy", ".csv", ".wav")


def _load_gearbox(spec: str) -> Any:
    """A preset name, or a JSON file of gearbox parameters (``{"preset": ..., overrides}``)."""
    from model.physics.parameters import ParameterError

    path = Path(spec)
    if spec.endswith(".json") or path.is_file():
        try:
            return json.loads(path.read_text())
        except FileNotFoundError:
            raise ParameterError("--gearbox", f"no such file: {spec}") from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ParameterError("--gearbox", f"{spec} is not a readable JSON file: {exc}") from None
    return spec


def _check_output(out: Path, fs_hz: float) -> str | None:
    """Why ``out`` cannot be written (checked before any work), or None."""
    if out.suffix.lower() not in OUTPUT_FORMATS:
        return f"--out: unknown format {out.suffix!r}; use .npy, .csv or .wav"
    if out.suffix.lower() == ".wav" and fs_hz != int(fs_hz):
        return f"--fs-hz: a .wav file needs a whole-number sampling rate, got {fs_hz}"
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        return f"--out: the folder {parent} does not exist"
    if not os.access(parent, os.W_OK) or (out.exists() and not os.access(out, os.W_OK)):
        return f"--out: {out} is not writable"
    return None


#: Progress bars are drawn on stderr only when it is a terminal and ``--quiet`` is not given (a bar in a log
#: file or a docker build's output is a screenful of carriage returns); set by :func:`main`.
_PROGRESS = {"shown": True}


def _progress_shown() -> bool:
    return _PROGRESS["shown"]


class _LateProgressBar:
    """The simulate command's progress bar: shown, and tqdm imported, only once a run has lasted a second."""

    def __init__(self, desc: str, delay_s: float = 1.0):
        import time

        self._clock = time.monotonic
        self._start = self._clock()
        self._desc = desc
        self._delay_s = delay_s
        self._bar: Any = None

    def __call__(self, fraction: float) -> None:
        if self._bar is None:
            if not _progress_shown() or self._clock() - self._start < self._delay_s:
                return
            from tqdm import tqdm

            self._bar = tqdm(
                total=100,
                desc=self._desc,
                unit="%",
                file=sys.stderr,
                leave=False,
                bar_format="{desc}: {percentage:3.0f}%|{bar}| {elapsed}<{remaining}",
            )
        self._bar.update(round(100 * fraction) - self._bar.n)

    def __enter__(self) -> _LateProgressBar:
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._bar is not None:
            self._bar.close()


def _cmd_simulate(args: argparse.Namespace) -> int:
    from model.physics.simulation import simulate

    out = Path(args.out)
    problem = _check_output(out, args.fs_hz)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    gearbox = _load_gearbox(args.gearbox)
    # always validated: a negative or NaN degree is an error, 0 is the healthy state
    faults = {args.faulty_planet: args.degree_percent}
    with _LateProgressBar("simulate") as progress:
        result = simulate(
            gearbox,
            speed_rpm=args.speed_rpm,
            power_kw=args.power_kw,
            faults=faults,
            fs_hz=args.fs_hz,
            duration_s=args.duration_s,
            progress=progress,
            processes=args.processes if args.processes is not None else os.cpu_count() or 1,
        )
    from model.io.writers import write_signal

    write_signal(out, result.sensor_acceleration, result.fs_hz)
    if args.summary:
        summary = result.summary()
        summary["out"] = str(out)
        print(json.dumps(summary, indent=2))
    return 0


def settings() -> Any:
    """The ``PLANETSCOPE_*`` settings (:mod:`app.core.settings`); a bad one is an error naming the variable."""
    from pydantic import ValidationError

    from app.core.settings import Settings
    from model.errors import InputError

    try:
        return Settings()
    except ValidationError as exc:
        first = exc.errors()[0]
        name = "PLANETSCOPE_" + str(first["loc"][0]).upper() if first.get("loc") else "PLANETSCOPE_*"
        message = str(first["msg"]).removeprefix("Value error, ")
        raise InputError(name, f"{message}, got {first.get('input')!r}") from None


def max_upload_bytes() -> int:
    """The size limit of a record [bytes]: ``PLANETSCOPE_MAX_UPLOAD_MB`` (default 64) MiB."""
    limit: int = settings().max_upload_bytes
    return limit


def read_record_file(path: Path, *, format: str | None, channel: str | None, fs_hz: float | None, units: str) -> Any:
    """Read a record file through :func:`model.records.read_record`, the size checked before reading."""
    from model.io.records import RecordError, read_record

    limit = max_upload_bytes()
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise RecordError("record", f"cannot read {path}: {exc.strerror or exc}") from None
    if size > limit:
        raise RecordError(
            "record",
            f"{path} is {size / 2**20:.1f} MiB, over the limit of {limit / 2**20:g} MiB (PLANETSCOPE_MAX_UPLOAD_MB)",
        )
    return read_record(
        path.read_bytes(), format=format, filename=path.name, channel=channel, fs_hz=fs_hz, units=units, max_bytes=limit
    )


def _cmd_analyze(args: argparse.Namespace) -> int:
    from model.diagnosis.analysis import analyze
    from model.physics.parameters import resolve_gearbox

    gearbox = resolve_gearbox(_load_gearbox(args.gearbox))
    record = read_record_file(
        Path(args.record), format=args.format, channel=args.channel, fs_hz=args.fs_hz, units=args.units
    )
    band: Any = tuple(args.band) if args.band else args.band_rule
    result = analyze(
        record.samples,
        record.fs_hz,
        gearbox,
        speed_rpm=args.speed_rpm,
        band_hz=band,
        power_kw=args.power_kw,
        speed_profile_rpm=record.speed_rpm,
        tacho=record.tacho,
        speed_uncertainty_rpm=(
            args.speed_uncertainty_percent / 100.0 * args.speed_rpm if args.speed_rpm is not None else None
        ),
    )
    out = {
        "record": {
            "samples": int(record.samples.size),
            "fs_hz": record.fs_hz,
            "duration_s": record.duration_s,
            "sha256": record.sha256,
            "format": record.format,
            "channel": record.channel,
        },
        **result.as_dict(),
    }
    print(json.dumps(jsonable(out), indent=2))
    return 0


def template_cache() -> Any:
    """The service's own template cache: ``PLANETSCOPE_DATA_DIR/templates`` (default ``./data``), or the blob
    store of ``PLANETSCOPE_BLOB_URL``."""
    from app.persistence.blobs import blob_store
    from app.persistence.blobs import template_cache as cache_over

    return cache_over(blob_store(settings()))


class _ProgressBar:
    """A tqdm bar on stderr that shows only for work longer than a second."""

    def __init__(self, desc: str):
        from tqdm import tqdm

        self._bar = tqdm(
            total=100,
            desc=desc,
            unit="%",
            file=sys.stderr,
            delay=1.0,
            leave=False,
            bar_format="{desc}: {percentage:3.0f}%|{bar}| {elapsed}<{remaining}",
            disable=not _progress_shown(),
        )

    def __call__(self, fraction: float) -> None:
        self._bar.update(round(100 * fraction) - self._bar.n)

    def __enter__(self) -> _ProgressBar:
        return self

    def __exit__(self, *exc: Any) -> None:
        self._bar.close()


def _cmd_diagnose(args: argparse.Namespace) -> int:
    from model.diagnosis.chain import diagnose
    from model.diagnosis.severity import Thresholds
    from model.errors import InputError
    from model.physics.parameters import resolve_gearbox

    thresholds = Thresholds(args.watch_percent, args.alarm_percent)
    try:  # before any bank is built
        thresholds.validate()
    except InputError as exc:
        raise InputError("--watch-percent, --alarm-percent", exc.message) from None
    gearbox = resolve_gearbox(_load_gearbox(args.gearbox))
    record = read_record_file(
        Path(args.record), format=args.format, channel=args.channel, fs_hz=args.fs_hz, units=args.units
    )
    band: Any = tuple(args.band) if args.band else args.band_rule
    with _ProgressBar("templates") as bar:
        result = diagnose(
            record.samples,
            record.fs_hz,
            gearbox,
            speed_rpm=args.speed_rpm,
            power_kw=args.power_kw,
            band_hz=band,
            speed_profile_rpm=record.speed_rpm,
            tacho=record.tacho,
            cache=template_cache(),
            thresholds=thresholds,
            progress=bar,
            speed_uncertainty_percent=args.speed_uncertainty_percent,
            power_uncertainty_kw=args.power_uncertainty_kw,
        )
    out = {
        "record": {
            "samples": int(record.samples.size),
            "fs_hz": record.fs_hz,
            "duration_s": record.duration_s,
            "sha256": record.sha256,
            "format": record.format,
            "channel": record.channel,
        },
        **result.as_dict(),
    }
    print(json.dumps(jsonable(out), indent=2))
    return 0


#: ``--wait``: when none of the jobs has started after this long and no node works on the database, nothing
#: serves it; an idle service or worker claims a queued job within a second or so [s].
FOLLOW_IDLE_S = 15.0


def _follow(sessions: Any, job_ids: list[str], what: str, poll_s: float = 5.0, idle_s: float | None = None) -> int:
    """Follow ``job_ids`` until each has ended, with a progress bar of the ended ones on stderr (its counts of
    done, running, queued and failed beside it), then one summary line; 0 when all are done, 1 when some
    failed, 3 (at once, after ``idle_s``) when none has started and no service or worker serves the database:
    waiting would be for ever. ``idle_s`` defaults to :data:`FOLLOW_IDLE_S` [s]."""
    import time

    from tqdm import tqdm

    if idle_s is None:
        idle_s = FOLLOW_IDLE_S

    from app.jobs.fleet import job_progress, working_nodes

    first = time.monotonic()
    started = False
    with tqdm(
        total=len(job_ids), desc=what, unit="job", file=sys.stderr, leave=False, disable=not _progress_shown()
    ) as bar:
        while True:
            counts = job_progress(sessions, job_ids)
            ended = sum(counts.get(s, 0) for s in ("done", "failed", "cancelled"))
            failed = ended - counts.get("done", 0)
            started = started or counts.get("queued", 0) < len(job_ids)
            bar.set_postfix(
                done=counts.get("done", 0),
                running=counts.get("running", 0),
                queued=counts.get("queued", 0),
                failed=failed,
                refresh=False,
            )
            bar.update(ended - bar.n)
            if ended == len(job_ids):
                break
            if not started and time.monotonic() - first >= idle_s and not working_nodes(sessions, settings().lease_s):
                bar.close()
                print(
                    f"error: {what}: none of the {len(job_ids)} jobs started in {idle_s:g} s and no service or "
                    "worker is working on this database: start `planetscope serve` or `planetscope worker` on it "
                    "(the same PLANETSCOPE_DATA_DIR or PLANETSCOPE_DATABASE_URL). The jobs stay queued and run "
                    "then; follow them with GET /v1/jobs/{id}",
                    file=sys.stderr,
                    flush=True,
                )
                return 3
            time.sleep(min(poll_s, idle_s) if not started else poll_s)
    print(f"{what}: {counts.get('done', 0)} done, {failed} failed, of {len(job_ids)}", file=sys.stderr, flush=True)
    return 0 if counts.get("done", 0) == ended else 1


def _cmd_reanalyze(args: argparse.Namespace) -> int:
    """``planetscope reanalyze``: queue re-analyses of stored diagnoses under the current model (app/jobs/fleet.py)."""

    from app.core.times import parse_time
    from app.jobs.fleet import queue_reanalysis
    from app.persistence.sessions import WriteSessions

    since = parse_time(args.since, "--since") if args.since is not None else None
    _, engine = _database()
    sessions = WriteSessions(engine)
    try:
        queued = queue_reanalysis(sessions, asset_id=args.asset, since=since, everything=args.all, chunk=args.chunk)
        print(json.dumps({"selected": queued["selected"], "queued": queued["queued"]}))
        if args.wait and queued["jobs"]:
            return _follow(sessions, queued["jobs"], "re-analyses")
    finally:
        engine.dispose()
    return 0


def _cmd_fleet_refresh(args: argparse.Namespace) -> int:
    """``planetscope fleet refresh``: recompute the fleet table from the diagnoses (app/jobs/fleet.py)."""
    from app.persistence.assets import rebuild_assets
    from app.persistence.sessions import WriteSessions

    _, engine = _database()
    try:
        print(json.dumps(rebuild_assets(WriteSessions(engine))))
    finally:
        engine.dispose()
    return 0


#: ``planetscope correct``: the option of each metadata field (the flags of ``analyze`` and ``diagnose``)
CORRECT_FLAGS = {
    "units": "--units",
    "fs_hz": "--fs-hz",
    "speed_rpm": "--speed-rpm",
    "speed_uncertainty_percent": "--speed-uncertainty-percent",
    "power_kw": "--power-kw",
    "power_uncertainty_kw": "--power-uncertainty-kw",
    "gearbox": "--gearbox",
    "sensor_angle_deg": "--sensor-angle-deg",
    "format": "--format",
    "channel": "--channel",
    "envelope_band_rule": "--band-rule",
    "watch_percent": "--watch-percent",
    "alarm_percent": "--alarm-percent",
}


#: Inputs the model names otherwise than the option that gives them
_FIELD_FLAGS = {**CORRECT_FLAGS, "band_hz": "--band"}


def _flag_for(parser: argparse.ArgumentParser, field: Any) -> Any:
    """The option of any command that gives the model's input ``field`` (``fs_hz`` → ``--fs-hz``), or the field as
    the model names it (``gearbox.preset``)."""
    if not isinstance(field, str):
        return field
    if field in _FIELD_FLAGS:
        return _FIELD_FLAGS[field]
    flag = "--" + field.replace("_", "-")
    parsers = [parser]
    options: set[str] = set()
    while parsers:
        p = parsers.pop()
        for action in p._actions:
            options.update(action.option_strings)
            if isinstance(action, argparse._SubParsersAction):
                parsers.extend(action.choices.values())
    return flag if flag in options else field


def _in_flags(message: str) -> str:
    """A message of the model's, which names its inputs as the API does (``pass fs_hz [Hz] in the metadata``,
    ``pass format=f32le``), in the command line's words (``--fs-hz``, ``--format f32le``)."""
    import re

    message = message.replace(" in the metadata", "")
    message = re.sub(r"\b(" + "|".join(CORRECT_FLAGS) + r")=(\s?)", lambda m: CORRECT_FLAGS[m.group(1)] + " ", message)
    # as plain words only the names no sentence uses otherwise (fs_hz, not format or units)
    names = [n for n in CORRECT_FLAGS if "_" in n]
    return re.sub(r"(?<![-\w])(" + "|".join(names) + r")\b(?![-=])", lambda m: CORRECT_FLAGS[m.group(1)], message)


def _flag_of(loc: Sequence[Any]) -> str:
    """The option a problem's ``loc`` names (``["body", "metadata", "fs_hz"]`` → ``--fs-hz``)."""
    parts = [str(p) for p in loc]
    if parts[:2] == ["body", "metadata"] and len(parts) > 2:
        flag = CORRECT_FLAGS.get(parts[2])
        if flag is not None:
            return ".".join([flag, *parts[3:]])
        return f"metadata.{'.'.join(parts[2:])}"
    return ".".join(parts[1:]) or "DIAGNOSIS_ID"


def _correct_changes(args: argparse.Namespace) -> dict[str, Any]:
    """The corrected fields the options give (``--unset NAME``: the upload's default, e.g. an estimated speed)."""
    from model.errors import InputError

    changes: dict[str, Any] = {}
    for name in args.unset or ():
        field = name.lstrip("-").replace("-", "_")
        field = {"band_rule": "envelope_band_rule"}.get(field, field)
        if field not in CORRECT_FLAGS:
            known = ", ".join(flag.lstrip("-") for flag in CORRECT_FLAGS.values())
            raise InputError("--unset", f"{name!r} is not a metadata option; one of {known}")
        changes[field] = None
    for field, flag in CORRECT_FLAGS.items():
        value = getattr(args, field)
        if value is None:
            continue
        if field in changes:
            raise InputError(flag, f"given and unset (--unset {flag.lstrip('-')}) at once")
        if field == "gearbox":
            value = _load_gearbox(value)
            value = {"preset": value} if isinstance(value, str) else value
        changes[field] = value
    if not changes:
        raise InputError("correct", f"give the fields to correct: {', '.join(CORRECT_FLAGS.values())} or --unset")
    return changes


def _cmd_correct(args: argparse.Namespace) -> int:
    """``planetscope correct``: a new diagnosis of a stored record with corrected metadata, superseding the old one
    (app/web/corrections.py; the same checks and answers as POST /v1/diagnoses/{diagnosis_id}/corrections)."""
    from pydantic import ValidationError

    from app.core.problems import Problem
    from app.persistence import repository as repo
    from app.persistence.blobs import BlobMissing, RecordStore, blob_store
    from app.persistence.sessions import WriteSessions
    from app.web import corrections
    from app.web.documents import diagnosis_document
    from app.web.schemas import CorrectedMetadata
    from model.errors import InputError

    changes = _correct_changes(args)
    try:
        CorrectedMetadata.model_validate(changes)
    except ValidationError as exc:
        first = exc.errors()[0]
        raise InputError(_flag_of(["body", "metadata", *first["loc"]]), str(first["msg"])) from None
    config = settings()
    records = RecordStore(blob_store(config), "records/")
    sessions, engine = _database()
    writer = WriteSessions(engine)
    try:
        with sessions() as session:
            old = repo.get_diagnosis(session, args.diagnosis_id)
        if old is None:
            raise InputError("DIAGNOSIS_ID", f"no diagnosis {args.diagnosis_id!r}")
        try:
            try:
                data = records.get(old.record_sha256)
            except (BlobMissing, ValueError):
                corrections.merged_metadata(old, changes)
                raise corrections.gone_problem(old) from None
            checked, fields = corrections.check_correction(old, changes, data, config)
            row, created = None, False
            if old.superseded_by is None:
                if not fields:
                    raise corrections.nothing_to_correct()
                with writer() as session:
                    try:
                        row, created = repo.accept_correction(
                            session,
                            diagnosis_id=old.id,
                            owner="cli:correct",
                            meta=checked.stored_meta,
                            record_info=checked.record_info,
                            corrected_fields=fields,
                            records=records,
                            quota_exempt=True,
                        )
                    except repo.RecordGone:
                        raise corrections.gone_problem(old) from None
            else:
                with sessions() as session:
                    row = repo.get_diagnosis(session, old.superseded_by)
            if row is None:
                raise InputError("DIAGNOSIS_ID", f"no diagnosis {args.diagnosis_id!r}")
            if not created and not corrections.same_correction(row, checked.stored_meta):
                raise corrections.superseded_conflict(old, row)
        except Problem as problem:
            loc = (problem.errors or [{}])[0].get("loc") or []
            where = _flag_of(loc) if loc else "DIAGNOSIS_ID"
            message = (problem.errors or [{}])[0].get("msg") or problem.detail
            print(f"error: {where}: {message}", file=sys.stderr)
            return 2
        summary = {
            "diagnosis_id": row.id,
            "supersedes": row.supersedes,
            "corrected_fields": list(row.corrected_fields or []),
            "job_id": row.job_id,
            "status": row.status,
            "created": created,
        }
        print(json.dumps(summary), flush=True)
        if not args.wait:
            return 0
        if row.status == "pending" and row.job_id is not None:
            code = _follow(writer, [row.job_id], "correction", poll_s=1.0)
            if code == 3:
                return 3
        with sessions() as session:
            done = repo.get_diagnosis(session, row.id)
        if done is None:
            print(f"error: diagnosis {row.id} is gone (refused and discarded meanwhile)", file=sys.stderr)
            return 2
        if created and done.status == "failed" and done.error and done.error.get("field"):
            # refused by the analysis while the command waited: not kept, as the route's 422
            with writer() as session:
                repo.discard_diagnosis(session, done.id, records)
            field = str(done.error["field"])
            flag = _flag_of(["body", *field.split(".")]) if field.startswith("metadata.") else field
            print(f"error: {flag}: {done.error.get('detail')}; the correction was not kept", file=sys.stderr)
            return 2
        doc = jsonable(diagnosis_document(done))
        print(
            json.dumps(
                {
                    "diagnosis_id": done.id,
                    "status": done.status,
                    "state": done.state,
                    "degree_percent": done.degree_percent,
                    "rms": (doc.get("features") or {}).get("rms"),
                    "iso_10816_21_zone": (doc.get("iso_10816_21") or {}).get("zone"),
                    "supersedes": done.supersedes,
                    "error": done.error,
                }
            )
        )
        return 0 if done.status == "done" else 1
    finally:
        engine.dispose()


def _cmd_templates_envelope(args: argparse.Namespace, gearbox: Any) -> int:
    """``templates build --envelope``: queue the banks of a power curve as template jobs (app/jobs/fleet.py)."""
    from app.jobs.fleet import parse_curve, queue_envelope
    from app.persistence.sessions import WriteSessions
    from model.diagnosis.templates import DEFAULT_DEGREES
    from model.errors import InputError

    try:
        curve = parse_curve(args.envelope)
    except ValueError as exc:
        raise InputError("--envelope", str(exc)) from None
    _, engine = _database()
    sessions = WriteSessions(engine)
    try:
        queued = queue_envelope(sessions, gearbox, curve, args.fs_hz, args.degrees_percent or DEFAULT_DEGREES)
        print(json.dumps({k: v for k, v in queued.items() if k != "jobs"} | {"jobs": len(queued["jobs"])}))
        if args.wait and queued["jobs"]:
            return _follow(sessions, queued["jobs"], "banks")
    finally:
        engine.dispose()
    return 0


def _cmd_templates_build(args: argparse.Namespace) -> int:
    from model.diagnosis.chain import template_duration
    from model.diagnosis.templates import DEFAULT_DEGREES, build_bank
    from model.errors import InputError
    from model.physics.parameters import resolve_gearbox

    gearbox = resolve_gearbox(_load_gearbox(args.gearbox))
    if (args.envelope is None) == (args.speed_rpm is None):
        raise InputError("--speed-rpm", "give either --speed-rpm (one bank) or --envelope (a power curve)")
    if args.envelope is not None:
        return _cmd_templates_envelope(args, gearbox)
    duration = args.duration_s if args.duration_s is not None else template_duration(args.speed_rpm)
    with _ProgressBar("templates") as bar:
        bank = build_bank(
            gearbox,
            args.speed_rpm,
            args.power_kw,
            fs_hz=args.fs_hz,
            duration_s=duration,
            degrees=args.degrees_percent or DEFAULT_DEGREES,
            cache=template_cache(),
            progress=bar,
        )
    print(
        json.dumps(
            jsonable(
                {
                    "template_set_id": bank.key,
                    "speed_rpm": bank.speed_rpm,
                    "power_kw": bank.power_kw,
                    "fs_hz": bank.fs_hz,
                    "duration_s": bank.duration_s,
                    "degrees_percent": bank.degrees,
                    "path": str(template_cache().path(bank.key)),
                    "build_seconds": bank.build_seconds,
                }
            ),
            indent=2,
        )
    )
    return 0


def _key_store() -> Any:
    from app.access.keys import KeyStore
    from model.errors import InputError

    path = settings().api_keys_file
    if path is None:
        raise InputError("PLANETSCOPE_API_KEYS_FILE", "set it to the keys file's path (it is created if absent)")
    return KeyStore(path)


def _cmd_keys_create(args: argparse.Namespace) -> int:
    from app.access.keys import parse_assets, parse_scopes

    scopes, assets = parse_scopes(args.scopes), parse_assets(args.assets)
    key = _key_store().create(args.name, scopes, assets)
    # the key is shown once, as the last word of the output
    print(
        f"created key {args.name!r} (scopes {','.join(scopes)}; assets {','.join(assets)}); "
        f"store it now, it is not kept: {key}"
    )
    return 0


def _cmd_keys_list(args: argparse.Namespace) -> int:
    keys = _key_store().load()
    print(
        json.dumps(
            [
                {
                    "id": k.id,
                    "name": k.name,
                    "scopes": list(k.scopes),
                    "assets": list(k.assets),
                    "created_at": k.created_at,
                }
                for k in keys
            ],
            indent=2,
        )
    )
    return 0


def _cmd_keys_revoke(args: argparse.Namespace) -> int:
    _key_store().revoke(args.name)
    print(f"revoked key {args.name!r}")
    return 0


def _cmd_serve(args: argparse.Namespace) -> int:
    import uvicorn

    from app.access.auth import is_loopback
    from app.core import logs
    from app.web.application import create_app

    config = settings()
    if config.api_keys_file is None and not is_loopback(args.host):
        print(
            f"error: --host {args.host}: the service has no API keys (PLANETSCOPE_API_KEYS_FILE is unset) and "
            "serves only a loopback address without them; create keys with 'planetscope keys create' and set "
            "PLANETSCOPE_API_KEYS_FILE, or bind 127.0.0.1",
            file=sys.stderr,
        )
        return 2
    # the bound name is a Host the service answers (app/web/origin.py: other names are refused, against DNS rebinding)
    config.bind_host = args.host
    logs.configure(config.log_level)
    if config.api_keys_file is None:
        print(
            f"planetscope: no API keys configured; serving without authentication on {args.host} (loopback only)",
            file=sys.stderr,
        )
    import signal

    # uvicorn re-raises the SIGTERM it handled once its graceful shutdown is done; exit 0 instead, so that
    # interpreter clean-up (the worker pool's semaphores) runs and supervisors see a clean stop
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    from app.web.protocol import guarded_protocol

    # the connection limit and the header deadline are the protocol's (uvicorn has no header timeout, and its
    # limit_concurrency answers plain text): app/web/protocol.py
    uvicorn.run(
        create_app(config),
        host=args.host,
        port=args.port,
        log_config=None,
        access_log=False,
        timeout_graceful_shutdown=args.graceful_timeout_s,
        server_header=False,
        http=guarded_protocol(config.header_timeout_s, config.max_connections),
        timeout_keep_alive=5,
    )
    return 0


def _cmd_worker(args: argparse.Namespace) -> int:
    """``planetscope worker``: run the jobs the procrastinate queue delivers, on this node's worker pool."""
    import asyncio

    from app.core import logs

    config = settings()
    if config.queue != "procrastinate":
        print("error: `planetscope worker` needs PLANETSCOPE_QUEUE=procrastinate (and PostgreSQL)", file=sys.stderr)
        return 2
    if not config.sqlalchemy_url.startswith("postgresql"):
        print(
            "error: PLANETSCOPE_QUEUE=procrastinate needs PostgreSQL: PLANETSCOPE_DATABASE_URL=postgresql+psycopg://...",
            file=sys.stderr,
        )
        return 2
    logs.configure(config.log_level)
    from app.jobs.worker import run_worker

    return asyncio.run(run_worker(config))


def _database() -> tuple[Any, Any]:
    """The service's database (migrated), as the running service sees it: (sessionmaker, engine)."""
    from app.persistence.db import make_engine, migrate
    from app.persistence.sessions import make_sessionmaker

    url = settings().sqlalchemy_url
    migrate(url)
    engine = make_engine(url)
    return make_sessionmaker(engine), engine


@contextlib.contextmanager
def _session() -> Iterator[Any]:
    """One session on the service's database (:func:`_database`), its engine disposed after."""
    sessions, engine = _database()
    try:
        with sessions() as session:
            yield session
    finally:
        engine.dispose()


def _cmd_baseline_set(args: argparse.Namespace) -> int:
    from app.core.times import parse_time
    from app.jobs.baselines import BaselineProblem, baseline_document, make_baseline
    from app.persistence import repository as repo

    if bool(args.diagnosis_ids) == bool(args.since or args.until):
        print(
            "error: baseline set: give --diagnosis-ids or a period (--since, --until), not both or neither",
            file=sys.stderr,
        )
        return 2

    since = parse_time(args.since, "--since") if args.since is not None else None
    until = parse_time(args.until, "--until") if args.until is not None else None
    sessions, engine = _database()
    try:
        with sessions() as session:
            rows = repo.baseline_candidates(session, args.asset, args.diagnosis_ids or None, since, until)
        selection = (
            {"diagnosis_ids": args.diagnosis_ids} if args.diagnosis_ids else {"since": args.since, "until": args.until}
        )
        try:
            row = make_baseline(rows, args.asset, selection, "command line", args.diagnosis_ids or None)
        except BaselineProblem as exc:
            print(f"error: diagnosis_ids: {exc.message}", file=sys.stderr)
            return 2
        with sessions() as session:
            repo.put_baseline(session, row)
        print(json.dumps(jsonable(baseline_document(row, rows)), indent=2))
    finally:
        engine.dispose()
    return 0


def _cmd_events_add(args: argparse.Namespace) -> int:
    """Record an asset event in the service's database, as ``POST /v1/assets/{asset_id}/events`` does."""
    import re

    from pydantic import ValidationError

    from app.core.times import in_the_future, parse_time
    from app.persistence import repository as repo
    from app.web.documents import event_document
    from app.web.schemas import ASSET_PATTERN, AssetEventRequest

    if not re.fullmatch(ASSET_PATTERN, args.asset):
        print(f"error: ASSET: {args.asset!r} is not an asset id (letters, digits, . _ -)", file=sys.stderr)
        return EXIT_BAD_INPUT
    at = parse_time(args.at, "--at")
    try:  # the route's own body: its type, its note's length
        AssetEventRequest(type=args.type, at=at, note=args.note)
    except ValidationError as exc:
        error = exc.errors()[0]
        print(f"error: --{error['loc'][0]}: {error['msg']}", file=sys.stderr)
        return EXIT_BAD_INPUT
    late = in_the_future(at, settings().clock_skew_s)
    if late is not None:
        print(f"error: --at: {late}", file=sys.stderr)
        return EXIT_BAD_INPUT
    sessions, engine = _database()
    try:
        with sessions() as session:
            try:
                row, created = repo.add_event(session, args.asset, args.type, at, args.note, "command line")
            except repo.EventConflict as exc:
                print(
                    f"error: --note: a {args.type} event of {args.asset} at {args.at} is recorded already "
                    f"({exc.existing.id}) with another note",
                    file=sys.stderr,
                )
                return EXIT_BAD_INPUT
            print(json.dumps({**jsonable(event_document(row)), "created": created}, indent=2))
    finally:
        engine.dispose()
    return 0


def _cmd_events_list(args: argparse.Namespace) -> int:
    from app.core.times import parse_time
    from app.persistence import repository as repo
    from app.web.documents import event_document

    since = parse_time(args.since, "--since") if args.since is not None else None
    until = parse_time(args.until, "--until") if args.until is not None else None
    sessions, engine = _database()
    try:
        with sessions() as session:
            rows = repo.list_events(session, args.asset, since, until, args.limit)
            print(json.dumps([jsonable(event_document(r)) for r in rows], indent=2))
    finally:
        engine.dispose()
    return 0


def _cmd_webhooks_add(args: argparse.Namespace) -> int:
    """Subscribe a receiver, as ``POST /v1/webhooks`` does; prints the webhook with its secret, this once."""
    from pydantic import ValidationError

    from app.core import netguard
    from app.persistence import outbox
    from app.web.routes.webhooks import webhook_document
    from app.web.schemas import WebhookRequest

    events = [e.strip() for e in args.events.split(",") if e.strip()]
    assets = [a.strip() for a in args.assets.split(",") if a.strip()] if args.assets else None
    try:  # the route's own body: the types, the asset selectors, the lengths
        WebhookRequest(
            url=args.url, events=events, asset_ids=assets, min_state=args.min_state, description=args.description
        )
    except ValidationError as exc:
        error = exc.errors()[0]
        flag = {"url": "URL", "events": "--events", "asset_ids": "--assets"}.get(
            str(error["loc"][0]), "--" + str(error["loc"][0])
        )
        print(f"error: {flag}: {error['msg']}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        netguard.resolve(args.url, settings().webhook_networks)
    except netguard.UnsafeURL as exc:
        print(f"error: URL: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    with _session() as session:
        row = outbox.create_webhook(session, args.url, events, assets, args.min_state, args.description, "command line")
        print(json.dumps(webhook_document(row, secret=True).model_dump(mode="json"), indent=2))
    return 0


def _cmd_webhooks_list(args: argparse.Namespace) -> int:
    from app.persistence import outbox
    from app.web.routes.webhooks import webhook_document

    with _session() as session:
        docs = [
            webhook_document(r, deliveries=outbox.delivery_counts(session, r.id)).model_dump(mode="json")
            for r in outbox.list_webhooks(session)
        ]
    print(json.dumps(docs, indent=2))
    return 0


def _cmd_webhooks_rm(args: argparse.Namespace) -> int:
    from app.persistence import outbox

    with _session() as session:
        if not outbox.delete_webhook(session, args.webhook):
            print(f"error: WEBHOOK: no webhook {args.webhook!r}", file=sys.stderr)
            return EXIT_BAD_INPUT
    return 0


def _cmd_webhooks_deliveries(args: argparse.Namespace) -> int:
    from app.persistence import outbox
    from app.web.routes.webhooks import delivery_document

    with _session() as session:
        if outbox.get_webhook(session, args.webhook) is None:
            print(f"error: WEBHOOK: no webhook {args.webhook!r}", file=sys.stderr)
            return EXIT_BAD_INPUT
        rows = outbox.list_deliveries(session, args.webhook, args.status, args.limit)
        print(json.dumps([delivery_document(d, n).model_dump(mode="json") for d, n in rows], indent=2))
    return 0


def _cmd_webhooks_redeliver(args: argparse.Namespace) -> int:
    from app.persistence import outbox

    with _session() as session:
        row = outbox.redeliver(session, args.webhook, args.delivery)
        if row is None:
            print(f"error: DELIVERY: no delivery {args.delivery!r} of webhook {args.webhook!r}", file=sys.stderr)
            return EXIT_BAD_INPUT
        print(json.dumps({"id": row.id, "status": row.status}, indent=2))
    return 0


def _cmd_asset_show(args: argparse.Namespace) -> int:
    """Print an asset's fleet row and its fused condition (``GET /v1/assets`` item and
    ``GET /v1/assets/{asset_id}/condition``) as JSON; exit 2 naming the asset when it has no diagnosis."""
    from app.persistence import conditions
    from app.persistence import repository as repo
    from app.web.documents import asset_summary, condition_document

    sessions, engine = _database()
    try:
        with sessions() as session:
            row = repo.get_asset(session, args.asset)
            if row is None:
                print(f"error: asset {args.asset!r} has no diagnoses", file=sys.stderr)
                return 2
            base = repo.get_baseline(session, args.asset)
            doc = row.condition if row.condition is not None else conditions.compute(session, args.asset)
            summary = asset_summary(row, base.id if base is not None else None)
            summary["condition"] = condition_document(args.asset, doc)
            print(json.dumps(jsonable(summary), indent=2))
    finally:
        engine.dispose()
    return 0


def _cmd_baseline_show(args: argparse.Namespace) -> int:
    from app.jobs.baselines import baseline_document
    from app.persistence import repository as repo

    sessions, engine = _database()
    try:
        with sessions() as session:
            row = repo.get_baseline(session, args.asset)
            if row is None:
                print(f"error: asset {args.asset!r} has no baseline", file=sys.stderr)
                return 2
            records = repo.baseline_candidates(session, args.asset, list(row.diagnosis_ids), None, None)
            print(json.dumps(jsonable(baseline_document(row, records)), indent=2))
    finally:
        engine.dispose()
    return 0


def _cmd_baseline_clear(args: argparse.Namespace) -> int:
    from app.persistence import repository as repo

    sessions, engine = _database()
    try:
        with sessions() as session:
            if not repo.delete_baseline(session, args.asset):
                print(f"error: asset {args.asset!r} has no baseline", file=sys.stderr)
                return 2
    finally:
        engine.dispose()
    print(f"cleared the baseline of {args.asset}")
    return 0


def _cmd_openapi(args: argparse.Namespace) -> int:
    """The service's OpenAPI document (what ``/openapi.json`` serves), on stdout or into ``--out``."""
    from app.core.settings import Settings
    from app.web.application import create_app
    from app.web.openapi import render

    text = render(create_app(Settings()).openapi())
    if args.out is None:
        sys.stdout.write(text)
        return 0
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(f"wrote {out}")
    return 0


def _number(kind: type, *, above: float | None = None, lo: float | None = None, hi: float | None = None) -> Any:
    """An argparse type: a finite ``kind`` > ``above``, or within [``lo``, ``hi``]; refused at parse time, before
    any work, with the option's name (argparse adds it)."""

    def parse(text: str) -> Any:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a {kind.__name__}, got {text!r}") from None
        if not np.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be finite, got {text}")
        if above is not None and not value > above:
            raise argparse.ArgumentTypeError(f"must be > {above:g}, got {text}")
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            span = f"≥ {lo:g}" if hi is None else f"within {lo:g}-{hi:g}"
            raise argparse.ArgumentTypeError(f"must be {span}, got {text}")
        return value

    parse.__name__ = kind.__name__
    return parse


def _positive(kind: type = float) -> Any:
    """A power, a rate, a speed, a count: > 0."""
    return _number(kind, above=0)


_non_negative = _number(float, lo=0.0)  # an uncertainty
_port = _number(int, lo=0, hi=65535)  # a TCP port (0: any free one)
_percent = _number(float, lo=0.0, hi=100.0)  # a degree threshold


def _add_record_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("record", help="the record file (csv, npy, wav, f32le, json, uff, tdms, hdf5, mat, mdf)")
    parser.add_argument("--format", default=None, help="the file's format when its name does not tell")
    parser.add_argument("--channel", default=None, help="csv column, array column, or TDMS group/channel")
    parser.add_argument("--fs-hz", type=_positive(), default=None, help="sampling rate [Hz] unless the file carries it")
    parser.add_argument("--units", default="m/s2", choices=("m/s2", "g"), help="units of the samples")
    parser.add_argument(
        "--speed-rpm", type=_positive(), default=None, help="carrier speed [rpm]; estimated from the record when absent"
    )
    parser.add_argument(
        "--speed-uncertainty-percent",
        type=_non_negative,
        default=1.0,
        help="standard uncertainty of --speed-rpm [%% of it] (default 1: a SCADA mean); the speed is refined from "
        "the record's lines within it; 0 takes it as exact",
    )
    parser.add_argument(
        "--power-kw",
        type=_positive(),
        default=None,
        help="transmitted power [kW]; diagnose without it averages the verdict over 25-100 %% of rated power",
    )
    parser.add_argument("--gearbox", default="paper-2mw", help="preset name or FILE.json (default paper-2mw)")
    parser.add_argument(
        "--band",
        type=float,
        nargs=2,
        metavar=("LO", "HI"),
        default=None,
        help="envelope band [Hz] (default: chosen automatically)",
    )
    parser.add_argument(
        "--band-rule",
        default="auto",
        choices=("auto", "kurtogram"),
        help="how the band is chosen when --band is absent (default auto: mesh orders)",
    )


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    from model.version import MODEL_VERSION

    try:
        package = version("planetscope")
    except PackageNotFoundError:  # run from a tree that is not installed
        package = "unknown"
    return f"planetscope {package} (model {MODEL_VERSION})"


#: Exit statuses: 0 done; 1 a failure while working (a job failed, the database cannot be reached); 2 bad input
#: (an option, a file, a threshold: the message names it); 3 nothing runs the queued jobs (``--wait``).
EXIT_FAILED, EXIT_BAD_INPUT, EXIT_NOTHING_RUNS = 1, 2, 3


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="planetscope",
        description=__doc__.splitlines()[0],
        epilog="Exit status: 0 done, 1 a failure while working (a job failed, the database cannot be reached), "
        "2 bad input (the message names the option), 3 nothing runs the queued jobs (--wait).",
    )
    parser.add_argument("--version", action="version", version=_version())
    parser.add_argument(
        "--quiet", action="store_true", help="no progress bars (they are drawn only on a terminal anyway)"
    )
    parser.add_argument("--debug", action="store_true", help="on a failure, the Python traceback instead of one line")
    sub = parser.add_subparsers(dest="command", required=True)
    sim = sub.add_parser(
        "simulate",
        help="simulate a ring-gear accelerometer record with the joint model",
        description="Simulate the ring-gear sensor signal (docs/model.md) and write it to a file.",
    )
    sim.add_argument(
        "--degree-percent",
        type=float,
        required=True,
        help="looseness degree of the faulty planet's bearing, 0 <= d < 100 (0: healthy)",
    )
    sim.add_argument("--faulty-planet", type=int, default=1, help="which planet is loose (1-based; default 1)")
    sim.add_argument("--speed-rpm", type=float, default=12.0, help="carrier (rotor) speed [rpm] (default 12)")
    sim.add_argument("--power-kw", type=float, default=None, help="transmitted power [kW] (default: rated)")
    sim.add_argument("--fs-hz", type=float, default=5120.0, help="sampling rate [Hz] (default 5120)")
    sim.add_argument("--duration-s", type=float, default=30.0, help="record length [s] (default 30)")
    sim.add_argument("--gearbox", default="paper-2mw", help="preset name or FILE.json (default paper-2mw)")
    sim.add_argument("--out", required=True, help="output file: .npy, .csv or .wav")
    sim.add_argument("--summary", action="store_true", help="print a JSON summary to stdout")
    sim.add_argument(
        "--processes",
        type=int,
        default=None,
        help="time-parallel segments of the record, each in its own process (default: the usable cores; "
        "1: serial, the record bit for bit as the library's default; docs/model.md §10.5)",
    )
    sim.set_defaults(func=_cmd_simulate)
    ana = sub.add_parser(
        "analyze",
        help="spectra, envelope and planetary line features of a record (JSON)",
        description="Analyse a ring-gear acceleration record; print operating_point and features.",
    )
    _add_record_options(ana)
    ana.set_defaults(func=_cmd_analyze)
    dia = sub.add_parser(
        "diagnose",
        help="looseness severity of a record against simulated templates (JSON)",
        description="Diagnose planet-bearing outer-ring looseness in a ring-gear record. Templates "
        "are cached under $PLANETSCOPE_DATA_DIR/templates (default ./data).",
    )
    _add_record_options(dia)
    dia.add_argument(
        "--power-uncertainty-kw",
        type=_non_negative,
        default=None,
        help="standard uncertainty of --power-kw [kW] (default 5 %% of rated: a SCADA ten-minute mean; give the "
        "ten-minute standard deviation where SCADA has it); 0 takes it as exact",
    )
    dia.add_argument("--watch-percent", type=_percent, default=20.0, help="degree from which the state is watch")
    dia.add_argument("--alarm-percent", type=_percent, default=50.0, help="degree from which the state is alarm")
    dia.set_defaults(func=_cmd_diagnose)
    tpl = sub.add_parser("templates", help="template banks")
    tsub = tpl.add_subparsers(dest="templates_command", required=True)
    build = tsub.add_parser("build", help="build (or find) the template bank of an operating point")
    build.add_argument("--speed-rpm", type=float, default=None, help="carrier speed [rpm] (one bank, built here)")
    build.add_argument(
        "--envelope",
        nargs="+",
        metavar="RPM:KW",
        default=None,
        help="instead of one bank: a power curve of speed [rpm] : power [kW] pairs; queues the jobs of every "
        "bank a record on it can need, for the service's workers (serve's pool, or every planetscope worker)",
    )
    build.add_argument("--wait", action="store_true", help="with --envelope: follow the jobs until every bank is built")
    build.add_argument("--power-kw", type=float, default=None, help="transmitted power [kW] (default: rated)")
    build.add_argument("--fs-hz", type=float, default=5120.0, help="sampling rate [Hz] (default 5120)")
    build.add_argument(
        "--duration-s", type=float, default=None, help="record length [s] (default: whole carrier turns, at least 15 s)"
    )
    build.add_argument(
        "--degrees-percent",
        type=float,
        nargs="+",
        default=None,
        help="one-planet looseness degrees [%%] (default 0 1 2.5 5 10 15 20 30 ... 90)",
    )
    build.add_argument("--gearbox", default="paper-2mw", help="preset name or FILE.json (default paper-2mw)")
    build.set_defaults(func=_cmd_templates_build)
    serve = sub.add_parser(
        "serve",
        help="start the HTTP service (docs/api.md)",
        description="Start the REST service. Settings come from PLANETSCOPE_* variables: "
        "PLANETSCOPE_DATA_DIR (default ./data), PLANETSCOPE_DATABASE_URL, "
        "PLANETSCOPE_API_KEYS_FILE, PLANETSCOPE_WORKERS, PLANETSCOPE_MAX_UPLOAD_MB.",
    )
    serve.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    serve.add_argument("--port", type=_port, default=8000, help="TCP port (default 8000; 0: any free one)")
    serve.add_argument(
        "--graceful-timeout-s",
        type=float,
        default=30.0,
        help="on SIGTERM, how long in-flight requests may finish [s] (default 30)",
    )
    serve.set_defaults(func=_cmd_serve)
    worker = sub.add_parser(
        "worker",
        help="run jobs from the shared queue (PLANETSCOPE_QUEUE=procrastinate)",
        description="Run the diagnoses, simulations and template builds that the API nodes queue, on "
        "PLANETSCOPE_WORKERS local worker processes, until SIGTERM or Ctrl-C. Needs PLANETSCOPE_QUEUE="
        "procrastinate, PLANETSCOPE_DATABASE_URL (PostgreSQL) and, for several machines, "
        "PLANETSCOPE_BLOB_URL=s3://bucket/prefix.",
    )
    worker.set_defaults(func=_cmd_worker)
    api = sub.add_parser(
        "openapi",
        help="print the service's OpenAPI document",
        description="The OpenAPI document the service serves at /openapi.json, for generating clients; the "
        "repository's openapi/openapi.json is `planetscope openapi --out openapi/openapi.json`.",
    )
    api.add_argument("--out", default=None, help="write it to this file instead of stdout")
    api.set_defaults(func=_cmd_openapi)
    re = sub.add_parser(
        "reanalyze",
        help="re-run stored diagnoses under the current model (jobs for the service's workers)",
        description="Queue a re-analysis of each done diagnosis whose templates came from another model or "
        "analysis version (--all: every one), for the workers of the service's database; the new outcome "
        "replaces the diagnosis's and the old one is kept in its history.",
    )
    re.add_argument("--asset", default=None, help="only this asset's diagnoses")
    re.add_argument("--since", default=None, help="only records measured at or after this time (ISO 8601, UTC)")
    re.add_argument("--all", action="store_true", help="every done diagnosis, whatever its model version")
    re.add_argument("--chunk", type=_positive(int), default=500, help="jobs queued per transaction (default 500)")
    re.add_argument("--wait", action="store_true", help="follow the jobs until every one has ended")
    re.set_defaults(func=_cmd_reanalyze)
    fleet = sub.add_parser("fleet", help="the fleet table of the service's database")
    fsub = fleet.add_subparsers(dest="fleet_command", required=True)
    fsub.add_parser(
        "refresh",
        help="recompute every asset's fleet row from its diagnoses",
        description="Recompute the fleet table (GET /v1/assets) from the stored diagnoses: after a rolling "
        "upgrade from a version before the table, when old nodes wrote diagnoses without keeping it. Safe while "
        "the service runs; prints how many assets it holds.",
    ).set_defaults(func=_cmd_fleet_refresh)
    cor = sub.add_parser(
        "correct",
        help="diagnose a stored record again with corrected metadata (the new diagnosis supersedes the old)",
        description="Correct the metadata of a stored record: a new diagnosis of its stored bytes with the "
        "options given replacing the diagnosis's own (the others kept), checked as an upload is; the old diagnosis "
        "stays readable, marked superseded. The job runs on the workers of the service's database (PLANETSCOPE_"
        "DATA_DIR / PLANETSCOPE_DATABASE_URL). Exit 0 when queued (with --wait: done), 1 when the diagnosis "
        "failed, 2 for a refused option (named), 3 when no service or worker runs the job.",
    )
    cor.add_argument("diagnosis_id", metavar="DIAGNOSIS_ID", help="the diagnosis whose metadata was wrong (dg_...)")
    cor.add_argument("--units", default=None, choices=("m/s2", "g"), help="units of the samples")
    cor.add_argument("--fs-hz", dest="fs_hz", type=float, default=None, help="sampling rate [Hz]")
    cor.add_argument("--speed-rpm", dest="speed_rpm", type=float, default=None, help="carrier speed [rpm]")
    cor.add_argument(
        "--speed-uncertainty-percent",
        dest="speed_uncertainty_percent",
        type=float,
        default=None,
        help="standard uncertainty of the speed [%% of it]",
    )
    cor.add_argument("--power-kw", dest="power_kw", type=float, default=None, help="transmitted power [kW]")
    cor.add_argument(
        "--power-uncertainty-kw",
        dest="power_uncertainty_kw",
        type=float,
        default=None,
        help="standard uncertainty of the power [kW]",
    )
    cor.add_argument("--gearbox", default=None, help="preset name or FILE.json (replaces the gearbox whole)")
    cor.add_argument("--sensor-angle-deg", dest="sensor_angle_deg", type=float, default=None, help="sensor angle [deg]")
    cor.add_argument(
        "--format", default=None, help="the record's format (csv, npy, wav, f32le, json, uff, tdms, hdf5, mat, mdf)"
    )
    cor.add_argument("--channel", default=None, help="csv column, or TDMS group/channel")
    cor.add_argument(
        "--band-rule", dest="envelope_band_rule", default=None, choices=("auto", "kurtogram"), help="envelope band"
    )
    cor.add_argument("--watch-percent", dest="watch_percent", type=float, default=None, help="watch threshold [%%]")
    cor.add_argument("--alarm-percent", dest="alarm_percent", type=float, default=None, help="alarm threshold [%%]")
    cor.add_argument(
        "--unset",
        nargs="+",
        metavar="NAME",
        default=None,
        help="options back to the upload's default (e.g. speed-rpm: the speed estimated from the record)",
    )
    cor.add_argument("--wait", action="store_true", help="follow the diagnosis's job until it has ended")
    cor.set_defaults(func=_cmd_correct)
    base = sub.add_parser(
        "baseline",
        help="an asset's own healthy baseline in the service's database",
        description="Set, show or clear an asset's baseline: its own healthy records, per "
        "operating class, against which new diagnoses are judged by their change. "
        "Works on the database of PLANETSCOPE_DATA_DIR / PLANETSCOPE_DATABASE_URL.",
    )
    bsub = base.add_subparsers(dest="baseline_command", required=True)
    bset = bsub.add_parser("set", help="set the baseline from the asset's done diagnoses")
    bset.add_argument("asset", help="the asset id")
    bset.add_argument("--diagnosis-ids", nargs="+", default=None, help="the healthy diagnoses to rest on")
    bset.add_argument("--since", default=None, help="or every diagnosis measured from this time (ISO 8601 with zone)")
    bset.add_argument("--until", default=None, help="… and before this time")
    bset.set_defaults(func=_cmd_baseline_set)
    bshow = bsub.add_parser("show", help="the baseline and the records it rests on (JSON)")
    bshow.add_argument("asset")
    bshow.set_defaults(func=_cmd_baseline_show)
    bclear = bsub.add_parser("clear", help="remove the baseline")
    bclear.add_argument("asset")
    bclear.set_defaults(func=_cmd_baseline_clear)
    asset = sub.add_parser(
        "asset",
        help="one asset's fleet row and fused condition in the service's database",
        description="Show an asset as GET /v1/assets and GET /v1/assets/{asset_id}/condition do. Works on the "
        "database of PLANETSCOPE_DATA_DIR / PLANETSCOPE_DATABASE_URL.",
    )
    asub = asset.add_subparsers(dest="asset_command", required=True)
    ashow = asub.add_parser("show", help="the asset's latest diagnosis summary and its condition (JSON)")
    ashow.add_argument("asset", help="the asset id")
    ashow.set_defaults(func=_cmd_asset_show)
    events = sub.add_parser(
        "events",
        help="what was done to an asset (maintenance, a replaced bearing or sensor) in the service's database",
        description="Record or list an asset's events, as POST and GET /v1/assets/{asset_id}/events do. Works on "
        "the database of PLANETSCOPE_DATA_DIR / PLANETSCOPE_DATABASE_URL.",
    )
    esub = events.add_subparsers(dest="events_command", required=True)
    eadd = esub.add_parser("add", help="record an event (the same asset, type and time is the same event)")
    eadd.add_argument("asset", help="the asset id")
    eadd.add_argument("--type", required=True, choices=("maintenance", "bearing_replaced", "sensor_replaced"))
    eadd.add_argument("--at", required=True, help="when it was done (ISO 8601 with zone)")
    eadd.add_argument("--note", default=None, help="free text for the people who read the history")
    eadd.set_defaults(func=_cmd_events_add)
    elist = esub.add_parser("list", help="the asset's events, newest first (JSON)")
    elist.add_argument("asset")
    elist.add_argument("--since", default=None, help="at or after this time (ISO 8601 with zone)")
    elist.add_argument("--until", default=None, help="before this time")
    elist.add_argument("--limit", type=_positive(int), default=100, help="at most this many (default 100)")
    elist.set_defaults(func=_cmd_events_list)
    hooks = sub.add_parser(
        "webhooks",
        help="the receivers the service notifies (asset state changes, bad records, silent assets, failures)",
        description="Subscribe, list and remove webhooks, and read or redeliver their deliveries, as /v1/webhooks "
        "does. Works on the database of PLANETSCOPE_DATA_DIR / PLANETSCOPE_DATABASE_URL; the running service "
        "delivers.",
    )
    hsub = hooks.add_subparsers(dest="webhooks_command", required=True)
    hadd = hsub.add_parser("add", help="subscribe a URL; prints its signing secret, once")
    hadd.add_argument("url", metavar="URL", help="the receiver (http:// or https://, a public address unless allowed)")
    hadd.add_argument(
        "--events",
        required=True,
        help="comma-separated types: asset.state_changed, record.quality_bad, asset.silent, diagnosis.failed, "
        "job.failed",
    )
    hadd.add_argument("--assets", default=None, help="comma-separated asset ids or prefixes ending in * (default: all)")
    hadd.add_argument("--min-state", choices=("normal", "watch", "alarm"), default=None)
    hadd.add_argument("--description", default=None)
    hadd.set_defaults(func=_cmd_webhooks_add)
    hlist = hsub.add_parser("list", help="the webhooks and their deliveries by status (JSON; no secrets)")
    hlist.set_defaults(func=_cmd_webhooks_list)
    hrm = hsub.add_parser("rm", help="remove a webhook and its deliveries")
    hrm.add_argument("webhook", metavar="WEBHOOK")
    hrm.set_defaults(func=_cmd_webhooks_rm)
    hdel = hsub.add_parser("deliveries", help="a webhook's deliveries, newest first (JSON)")
    hdel.add_argument("webhook", metavar="WEBHOOK")
    hdel.add_argument("--status", choices=("pending", "delivered", "dead"), default=None)
    hdel.add_argument("--limit", type=_positive(int), default=100)
    hdel.set_defaults(func=_cmd_webhooks_deliveries)
    hre = hsub.add_parser("redeliver", help="deliver a dead or delivered notification again")
    hre.add_argument("webhook", metavar="WEBHOOK")
    hre.add_argument("delivery", metavar="DELIVERY")
    hre.set_defaults(func=_cmd_webhooks_redeliver)
    keys = sub.add_parser("keys", help="API keys of the service (PLANETSCOPE_API_KEYS_FILE)")
    ksub = keys.add_subparsers(dest="keys_command", required=True)
    create = ksub.add_parser("create", help="add a key and print it once")
    create.add_argument("--name", required=True, help="a name for the key (letters, digits, . _ -)")
    create.add_argument("--scopes", required=True, help="comma-separated: ingest, read, simulate, admin")
    create.add_argument("--assets", default="*", help="comma-separated asset ids, or '*' for all (default)")
    create.set_defaults(func=_cmd_keys_create)
    ksub.add_parser("list", help="the keys: names, scopes, assets (never the keys)").set_defaults(func=_cmd_keys_list)
    revoke = ksub.add_parser("revoke", help="remove a key")
    revoke.add_argument("name")
    revoke.set_defaults(func=_cmd_keys_revoke)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    from model.errors import InputError

    parser = build_parser()
    args = parser.parse_args(argv)
    _PROGRESS["shown"] = not args.quiet and sys.stderr.isatty()
    try:
        status: int = args.func(args)
        return status
    except InputError as exc:
        # the model names its inputs as the API does (fs_hz); the command line's user typed --fs-hz
        print(f"error: {_flag_for(parser, exc.field)}: {_in_flags(exc.message)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Exception as exc:
        if args.debug:
            raise
        print(f"error: {_failure(exc)} (--debug shows the traceback)", file=sys.stderr)
        return EXIT_FAILED


def _failure(exc: BaseException) -> str:
    """One line for a failure while working: what failed, without a traceback."""
    from sqlalchemy.exc import OperationalError

    if isinstance(exc, OperationalError):
        reason = str(exc.orig).strip().splitlines()[0] if exc.orig is not None else type(exc).__name__
        return f"PLANETSCOPE_DATABASE_URL: the database cannot be reached ({reason})"
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

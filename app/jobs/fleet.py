"""Fleet work: the template banks of a whole operating envelope, and the re-analysis of stored records under
the current model, queued as jobs for the service's workers.

``planetscope templates build --envelope 6:200 9:800 12:2000`` takes a power curve (carrier speed [rpm] and
power [kW] pairs), walks it in steps of a quarter of the bank grid's speed step (1 % of speed), and queues one
template job for every grid bank a record on the curve builds when it is diagnosed: the grid point nearest
to each point (:func:`model.diagnosis.templates.normalise_operating_point`; banks every 1 % of speed and 5 %
of rated power), the same key a diagnosis asks for. Banks already built are skipped, and a bank already
queued or building is not queued twice (the unique index on active builds), so the command can be repeated.
The jobs are run by whichever workers serve the database: ``serve``'s own pool (PLANETSCOPE_QUEUE=local) or
every ``planetscope worker``.

The fleet table itself is :mod:`app.persistence.assets`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from sqlalchemy import func, select

from app.persistence.db import DiagnosisRow


def parse_curve(pairs: Sequence[str]) -> list[tuple[float, float]]:
    """``["6:200", "12:2000"]`` → [(6.0, 200.0), (12.0, 2000.0)] sorted by speed; ValueError naming a bad pair."""
    curve = []
    for pair in pairs:
        for part in pair.replace(",", " ").split():
            speed, sep, power = part.partition(":")
            try:
                if not sep:
                    raise ValueError
                point = (float(speed), float(power))
            except ValueError:
                raise ValueError(f"--envelope takes SPEED_RPM:POWER_KW pairs, not {part!r}") from None
            if not (point[0] > 0 and point[1] > 0 and all(np.isfinite(point))):
                raise ValueError(f"--envelope: speed and power must be positive, not {part!r}")
            curve.append(point)
    if not curve:
        raise ValueError("--envelope needs at least one SPEED_RPM:POWER_KW pair")
    return sorted(curve)


def envelope_points(gearbox: Any, curve: Sequence[tuple[float, float]]) -> list[tuple[float, float]]:
    """The grid points (speed [rpm], power [kW]) of the banks that records on the power curve build."""
    from model.diagnosis.templates import SPEED_REUSE_TOLERANCE, normalise_operating_point

    speeds = np.array([s for s, _ in curve])
    powers = np.array([p for _, p in curve])
    lo, hi = float(speeds[0]), float(speeds[-1])
    samples = [lo]
    while samples[-1] < hi:
        samples.append(min(hi, samples[-1] * (1 + SPEED_REUSE_TOLERANCE / 4)))
    points: set[tuple[float, float]] = set()
    for speed in samples:
        power = float(np.interp(speed, speeds, powers))
        points.add(normalise_operating_point(gearbox, speed, power))
    return sorted(points)


def queue_envelope(
    sessions: Any, gearbox: Any, curve: Sequence[tuple[float, float]], fs_hz: float, degrees: Sequence[float]
) -> dict[str, Any]:
    """Queue the template jobs of the envelope: ``{"banks", "built", "queued", "jobs"}`` (the number of banks
    it needs, how many exist already, how many jobs were queued now, and the ids of the jobs that build the
    rest, new or already under way)."""
    from app.persistence.db import TemplateSetRow
    from app.persistence.jobrows import active_template_job, new_template_job
    from model.diagnosis.chain import template_duration
    from model.diagnosis.templates import BankSpec

    specs = {}
    for speed, power in envelope_points(gearbox, curve):
        spec = BankSpec.make(gearbox, speed, power, fs_hz, template_duration(speed), degrees)
        specs[spec.key] = spec
    built, queued, jobs = 0, 0, []
    with sessions() as session:
        for key, spec in specs.items():
            if session.get(TemplateSetRow, key) is not None:
                built += 1
                continue
            job = active_template_job(session, key)
            if job is None:
                job = new_template_job(session, key, spec.to_params(), owner="cli:envelope")
                queued += 1
            jobs.append(job.id)
        session.commit()
    return {"banks": len(specs), "built": built, "queued": queued, "jobs": jobs}


def job_progress(sessions: Any, job_ids: Sequence[str]) -> dict[str, int]:
    """How many of ``job_ids`` are in each status."""

    from app.persistence.db import JobRow

    with sessions() as session:
        return dict(
            session.execute(
                select(JobRow.status, func.count()).where(JobRow.id.in_(list(job_ids))).group_by(JobRow.status)
            ).all()
        )


def working_nodes(sessions: Any, lease_s: float) -> int:
    """Running jobs whose node renewed its lease in the last ``lease_s`` seconds: a sign that some service or
    worker serves the database (an idle one claims a queued job within its next round, about a second)."""
    import datetime as dt

    from app.persistence.db import JobRow
    from app.persistence.jobrows import JobStatus

    fresh = dt.datetime.now(dt.UTC) - dt.timedelta(seconds=lease_s)
    with sessions() as session:
        return int(
            session.scalar(
                select(func.count())
                .select_from(JobRow)
                .where(JobRow.status == JobStatus.RUNNING, JobRow.heartbeat_at >= fresh)
            )
            or 0
        )


def queue_reanalysis(
    sessions: Any,
    *,
    asset_id: str | None = None,
    since: Any = None,
    everything: bool = False,
    chunk: int = 500,
) -> dict[str, Any]:
    """Queue a re-analysis job for each done diagnosis (of ``asset_id``, measured at or after ``since``) that was
    matched with templates of another model or analysis version than the current one (``everything``: each
    done diagnosis), ``chunk`` jobs per transaction, asset by asset and each asset's oldest record first. A
    diagnosis whose re-analysis is already queued or running gets no second one. ``{"selected", "queued",
    "jobs"}``.

    Asset by asset, because an asset's condition waits for its last re-analysis and is then fused once
    (:func:`app.persistence.conditions.defer_to_reanalysis`): so each asset waits only for its own re-analyses,
    not for the whole fleet's.

    The jobs run after every other kind of work (their own kind, ``reanalysis``, lowest priority); each one
    re-runs the stored record through the current model, and its outcome replaces the diagnosis's while the
    replaced one moves to the diagnosis's ``history``. A failed re-analysis leaves the diagnosis as it was."""
    from sqlalchemy import or_

    from app.persistence.db import JobRow, TemplateSetRow
    from app.persistence.jobrows import ACTIVE, JobKind, JobStatus, new_id
    from model.diagnosis.analysis import ANALYSIS_VERSION
    from model.version import MODEL_VERSION

    query = (
        select(DiagnosisRow.id, DiagnosisRow.asset_id)
        .outerjoin(TemplateSetRow, TemplateSetRow.id == DiagnosisRow.template_set_id)
        .where(DiagnosisRow.status == "done")
    )
    if asset_id is not None:
        query = query.where(DiagnosisRow.asset_id == asset_id)
    if since is not None:
        query = query.where(DiagnosisRow.measured_at >= since)
    if not everything:
        query = query.where(
            or_(
                TemplateSetRow.id.is_(None),
                TemplateSetRow.model_version != MODEL_VERSION,
                TemplateSetRow.analysis_version != ANALYSIS_VERSION,
            )
        )
    with sessions() as session:
        selected = session.execute(
            query.order_by(DiagnosisRow.asset_id, DiagnosisRow.measured_at, DiagnosisRow.id)
        ).all()
        active = set(
            session.scalars(
                select(JobRow.dedup_key).where(JobRow.kind == JobKind.REANALYSIS, JobRow.status.in_(ACTIVE))
            ).all()
        )
    jobs: list[str] = []
    todo = [(d, a) for d, a in selected if f"re:{d}" not in active]
    for start in range(0, len(todo), chunk):
        with sessions() as session:
            for diagnosis_id, asset in todo[start : start + chunk]:
                job = JobRow(
                    id=new_id("job"),
                    kind=JobKind.REANALYSIS,
                    status=JobStatus.QUEUED,
                    progress=0.0,
                    params={"diagnosis_id": diagnosis_id},
                    dedup_key=f"re:{diagnosis_id}",
                    owner="cli:reanalyze",
                    asset_id=asset,
                    result_url=f"/v1/diagnoses/{diagnosis_id}",
                    attempts=0,
                )
                session.add(job)
                jobs.append(job.id)
            session.commit()
    return {"selected": len(selected), "queued": len(jobs), "jobs": jobs}

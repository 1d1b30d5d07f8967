"""Fleet work: the template banks of a whole operating envelope, queued as jobs for the service's workers.

``planetscope templates build --envelope 6:200 9:800 12:2000`` takes a power curve (carrier speed [rpm] and
power [kW] pairs), walks it in steps of a quarter of the bank grid's speed step (1 % of speed), and queues one
template job for every grid bank a record on the curve builds when it is diagnosed: the grid point nearest
to each point (:func:`model.diagnosis.templates.normalise_operating_point`; banks every 1 % of speed and 5 %
of rated power), the same key a diagnosis asks for. Banks already built are skipped, and a bank already
queued or building is not queued twice (the unique index on active builds), so the command can be repeated.
The jobs are run by whichever workers serve the database: ``serve``'s own pool (PLANETSCOPE_QUEUE=local) or
every ``planetscope worker``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np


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
    from app.db import TemplateSetRow
    from app.jobs.store import active_template_job, new_template_job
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
    from sqlalchemy import func, select

    from app.db import JobRow

    with sessions() as session:
        return dict(
            session.execute(
                select(JobRow.status, func.count()).where(JobRow.id.in_(list(job_ids))).group_by(JobRow.status)
            ).all()
        )

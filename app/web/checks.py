"""The checks of a request's gearbox and simulation size that an upload, a simulation and a template build
share, each a 422 problem naming the field to fix."""

from __future__ import annotations

import math
from typing import Any

from app.core.problems import field_problem
from app.core.settings import Settings
from model.errors import InputError


def resolve_gearbox_field(spec: Any, prefix: tuple[Any, ...], sensor_angle_deg: float | None = None) -> Any:
    """A validated :class:`model.physics.parameters.Gearbox` from a request's ``gearbox``; a 422 naming the field."""
    from model.physics.parameters import resolve_gearbox

    if sensor_angle_deg is not None:
        spec = dict(spec or {"preset": "paper-2mw"})
        path = dict(spec.get("path") or {}) if isinstance(spec.get("path"), dict) else spec.get("path")
        if isinstance(path, dict) and "sensor_angle_rad" not in path:
            path["sensor_angle_rad"] = math.radians(sensor_angle_deg)
            spec["path"] = path
    try:
        return resolve_gearbox(spec)
    except InputError as exc:
        field = exc.field if exc.field.startswith("gearbox") else f"gearbox.{exc.field}"
        raise field_problem(field, exc.message, prefix=prefix) from None
    except (TypeError, ValueError, ArithmeticError) as exc:
        raise field_problem("gearbox", f"not a valid parameter set: {exc}", prefix=prefix) from None


def check_budget(
    gearbox: Any,
    fs_hz: float,
    duration_s: float,
    settings: Settings,
    *,
    samples_field: str,
    gearbox_field: str,
    prefix: tuple[Any, ...],
    outputs: Any = (),
) -> None:
    """A 422 naming the field when one simulation of this size is over the cost budget (:mod:`app.jobs.cost`)."""
    from app.jobs.cost import check_cost, simulation_cost

    try:
        check_cost(
            simulation_cost(gearbox, fs_hz, duration_s, outputs),
            gearbox,
            max_seconds=settings.max_job_seconds,
            max_memory_bytes=int(settings.worker_memory_mb * 2**20),
            samples_field=samples_field,
            gearbox_field=gearbox_field,
        )
    except InputError as exc:
        raise field_problem(exc.field, exc.message, prefix=prefix) from None

"""Gearbox reference data: the named parameter sets and the fault-frequency table."""

from __future__ import annotations

import numpy as np
from fastapi import APIRouter

from app.web.checks import resolve_gearbox_field
from app.web.deps import ReadKey
from app.web.routes.common import PROBLEM_RESPONSES
from app.web.schemas import Kinematics, KinematicsRequest, PresetList

router = APIRouter(prefix="/v1", tags=["gearboxes"])

PRESET_DESCRIPTIONS = {
    "paper-2mw": "2 MW wind-turbine planetary stage of the reference paper (docs/model.md §9): "
    "86/19/33 teeth, 3 planets, 24-roller planet bearings"
}
#: the frame each frequency of the table is seen in
FRAMES = {
    "carrier": "fixed",
    "mesh": "fixed (= relative)",
    "sun": "fixed",
    "sun_relative": "carrier",
    "planet_spin": "carrier",
    "planet_spin_absolute": "fixed",
    "planet_pass": "fixed (ring sensor)",
    "cage": "carrier (relative to the inner ring)",
    "roller_pass_outer": "planet (outer race)",
    "roller_pass_inner": "planet (inner race)",
    "roller_spin": "cage",
}


@router.get("/gearboxes/presets", summary="the named parameter sets", responses=PROBLEM_RESPONSES)
def list_presets(principal: ReadKey) -> PresetList:
    from model.physics.parameters import PRESETS

    return PresetList.model_validate(
        {
            "items": [
                {"name": name, "description": PRESET_DESCRIPTIONS.get(name, ""), "parameters": box.to_dict()}
                for name, box in sorted(PRESETS.items())
            ],
            "next_cursor": None,
        }
    )


@router.post("/kinematics", summary="the fault-frequency table at a carrier speed", responses=PROBLEM_RESPONSES)
def post_kinematics(body: KinematicsRequest, principal: ReadKey) -> Kinematics:
    from model.physics.kinematics import kinematics

    gearbox = resolve_gearbox_field(body.gearbox, ("body",))
    table = kinematics(gearbox, body.speed_rpm).as_dict()
    frequencies = {k[:-3]: v for k, v in table.items() if k.endswith("_hz") and not isinstance(v, (tuple, list))}
    seen = {
        "outer_race_seen_hz": np.atleast_1d(table["outer_race_seen_hz"]).tolist(),
        "inner_race_seen_hz": np.atleast_1d(table["inner_race_seen_hz"]).tolist(),
    }
    return Kinematics.model_validate(
        {
            "speed_rpm": body.speed_rpm,
            "frequencies_hz": frequencies,
            "frames": {k: FRAMES.get(k, "") for k in frequencies},
            "ring_sensor_sidebands_hz": seen,
            "planet_spin_rad_s": table["planet_spin_rad_s"],
            "cage_rad_s": table["cage_rad_s"],
        }
    )

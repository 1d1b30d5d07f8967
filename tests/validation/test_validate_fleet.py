"""The fleet validation's two halves (benchmarks/validate_fleet.py): a turbine's pools kept as a NumPy archive and
judged again give the very outcome of the run that made them, so the condition's constants can be set on the
tuning split's records without simulating them again."""

from __future__ import annotations

import json

import numpy as np
import pytest

from benchmarks import validate_fleet as vf
from benchmarks.seeds import TUNING

GRID = np.arange(0.0, 100.0 + 1e-9, 0.5)


def _pool(loose: bool, rng: np.random.Generator) -> dict[float, list[dict]]:
    """Judged records as the simulation half makes them: a Gaussian change likelihood about a reading near the
    pool's degree, a broad-model evidence, a quality level, the change's median."""
    pool = {}
    for g in vf.GRID if loose else np.array([0.0]):
        entries = []
        for _ in range(vf.VARIANTS):
            centre = float(g + rng.normal(0.0, 8.0))
            entries.append(
                {
                    "log": -0.5 * ((GRID - centre) / 10.0) ** 2,
                    "grid": GRID,
                    "u": float(rng.normal(-5.0, 3.0)),
                    "quality": "good" if rng.random() < 0.6 else "uncertain",
                    "change": max(centre, 0.0),
                }
            )
        pool[float(g)] = entries
    return pool


@pytest.mark.parametrize("loose", [True, False])
def test_pools_kept_and_judged_again_give_the_same_outcome(tmp_path, loose):
    job = vf.Job("perturbed", TUNING[1], 0 if loose else 1, loose, False, not loose, 120.0, 2, False)
    rng = np.random.default_rng(5)
    pool = _pool(loose, rng)
    out = {"world": job.world, "seed": job.seed, "index": job.index, "loose": job.loose, "window_records": 8}
    state = np.random.default_rng([job.seed, 24, job.index]).bit_generator.state
    direct = vf.judge_turbine(job, out, pool, state)
    path = tmp_path / "turbine.npz"
    vf.save_pools(path, job, out, pool, state)
    again = vf.rejudge(str(path))
    direct.pop("cpu_s"), again.pop("cpu_s")
    assert json.loads(json.dumps(again, default=float)) == json.loads(json.dumps(direct, default=float))
    assert direct["records"] > 100
    if loose:
        assert direct["t20"] is not None and "at30" in direct


def test_a_refused_turbine_keeps_its_refusal(tmp_path):
    job = vf.Job("literature", TUNING[0], 4, False, False, False, 120.0, 2, False)
    out = {"world": job.world, "seed": job.seed, "index": job.index, "loose": False, "refused": True}
    path = tmp_path / "refused.npz"
    vf.save_pools(path, job, out, {}, {})
    assert vf.rejudge(str(path))["refused"] is True


def test_the_archive_holds_no_pickled_object(tmp_path):
    job = vf.Job("perturbed", TUNING[1], 1, False, False, False, 120.0, 2, False)
    path = tmp_path / "turbine.npz"
    vf.save_pools(path, job, {"loose": False}, _pool(False, np.random.default_rng(1)), {"bit_generator": "PCG64"})
    with np.load(path, allow_pickle=False) as z:  # would raise on an object array
        assert {k: z[k].dtype.kind for k in z.files}["quality"] == "U"

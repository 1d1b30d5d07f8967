"""The field validation's frozen split of random seeds: the seeds constants may be tuned on, and the seeds the
report is judged on, which no constant was ever set on.

A seed draws a whole validation world (``benchmarks.validate_field``: every turbine's constants, errors, path,
operating points and records) through ``numpy.random.default_rng([seed, study, index])``.

* ``TUNING``: the seeds past sessions measured the estimator's constants on — 20261216 (the validation's draw,
  on which BAND_ERROR, PATH_SHAPE_ERROR and the watch probability were tuned), 7 (BAND_ERROR_CORRELATION,
  model/diagnosis/causes.py), 11 and 12 (the mesh-cluster band errors, docs/notes/causes-exploration.md). Tune, explore
  and plot on these, as much as you like.
* ``HELD_OUT``: drawn at random (``secrets.randbelow``) on 2026-12-24 for issue #22 and never used to set any
  constant. They are named here only: tests/validation/test_split.py fails if one of their values appears in
  any other ``.py`` file of benchmarks/ or tests/, and ``validate_field`` draws them only when told
  ``--split held-out`` (or ``both``) and refuses them as a ``--seed``. A constant changed after looking at a
  held-out report spends them: draw new ones here and say so in the commit.
* ``FLEET_HELD_OUT``: the fleet validation's (``benchmarks.validate_fleet``) first held-out report (2026-12-24)
  was made on ``HELD_OUT`` and then the condition's constants were set on its tuning split: those seeds are spent
  for the fleet study (not for the single-record study, whose estimator did not change). Drawn at random
  (``secrets.randbelow``) on 2026-12-25 for issue #24's second report, before any constant was set; guarded as
  ``HELD_OUT`` is (tests/validation/test_split.py).
"""

from __future__ import annotations

TUNING: tuple[int, ...] = (20261216, 7, 11, 12)
HELD_OUT: tuple[int, ...] = (267203903, 536608209, 538925472, 895574032)
FLEET_HELD_OUT: tuple[int, ...] = (851615706, 199679848, 784967174, 554464282)

SPLITS: dict[str, tuple[int, ...]] = {"tuning": TUNING, "held-out": HELD_OUT, "fleet-held-out": FLEET_HELD_OUT}


class HeldOutSeed(ValueError):
    """A held-out seed asked for where only a tuning run may go."""


def check_tuning_seed(seed: int) -> int:
    """``seed`` if it may be tuned on; :class:`HeldOutSeed` if it is one of the held-out ones."""
    if seed in HELD_OUT or seed in FLEET_HELD_OUT:
        raise HeldOutSeed(
            f"seed {seed} is held out (benchmarks/seeds.py): it is drawn only by --split held-out or --split both, "
            "for the report, never as a seed to tune on"
        )
    return seed

"""The causes' templates and family grids are made once per bank, and never shared with templates derived from
them (a warm worker reads each bank's members once, not at every record)."""

from __future__ import annotations

import gc
import weakref
from dataclasses import replace

import numpy as np

from model import Gearbox, simulate
from model.diagnosis import causes
from model.diagnosis.analysis import analyze

FS = 5120.0


def _observation():
    x = simulate(Gearbox(), faults={1: 40.0}, duration_s=30.0).sensor_acceleration
    return causes.observe(analyze(x, FS, Gearbox(), speed_rpm=12.0), 3)


def test_a_banks_templates_and_grids_are_made_once_and_not_shared_by_derived_templates(bank_12rpm):
    obs = _observation()
    t = causes.templates_of(bank_12rpm, obs)
    assert causes.templates_of(bank_12rpm, obs) is t
    grids = causes.families(t)
    assert causes.families(t) is grids
    # the same grids, made afresh, are equal: caching changed nothing
    fresh = causes._families(causes._templates_of(bank_12rpm, obs), False)
    for name, grid in grids.items():
        np.testing.assert_array_equal(grid.fault, fresh[name].fault)
        np.testing.assert_array_equal(grid.bands, fresh[name].bands)
    # relative bands are their own grids
    relative = causes.families(t, relative_bands=True)
    assert relative is not grids
    assert not np.array_equal(relative["looseness_1"].bands, grids["looseness_1"].bands)
    # templates derived with fewer bands (a baseline holding fewer) get grids of their own shape
    fewer = replace(t, bands=t.bands[..., :1])
    assert causes.families(fewer)["looseness_1"].bands.shape[-1] == 1
    assert grids["looseness_1"].bands.shape[-1] == len(obs.band_names)


def test_a_banks_templates_go_with_the_bank_and_a_copy_makes_its_own(bank_12rpm):
    """The templates hold their bank: kept anywhere but on the bank itself, they would keep every bank the
    template cache ever let go of alive."""
    obs = _observation()
    copy = replace(bank_12rpm)
    assert causes.templates_of(copy, obs) is not causes.templates_of(bank_12rpm, obs)
    ref = weakref.ref(copy)
    del copy
    gc.collect()
    assert ref() is None

"""The Hertz law of a roller's line contact, d^(10/9), compiled without exp/log (docs/model.md §10.1).

A seed from the bits of d and two steps of a sixth-order iteration for d^(−1/9);
``tests/physics/test_kernel_fast.py`` checks its bounds. :func:`model.physics.forces.rollers`
inlines it.
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from .compiling import share_cache_stamp


# ---- the Hertz law without exp/log: d^(10/9) = d · d^(1/9), d^(1/9) = d · z^8 with z = d^(-1/9)
@intrinsic
def _float_bits(typingctx, x):
    """The IEEE-754 bits of a float64 as an int64 (a bit cast, no conversion)."""

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))

    return types.int64(types.float64), codegen


@intrinsic
def _bits_float(typingctx, x):
    """The float64 whose IEEE-754 bits are the int64 ``x``."""

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return types.float64(types.int64), codegen


#: Seed of z = d^(-1/9) from the bits of d: bits(z) ≈ (10/9) bits(1.0) − bits(d)/9 (the exponent
#: divided by −9, the mantissa linearly interpolated), offset so that its relative error is
#: within [−3.2 %, +2.9 %] for every normal d.
_SEED_OFFSET = float(0x3FF0000000000000) * 10.0 / 9.0 - 2.5e14
#: Taylor coefficients of (1 − r)^(−1/9) = Σ c_k r^k: c_k = c_{k−1} (k − 1 + 1/9) / k.
_C1 = 1.0 / 9.0
_C2 = _C1 * (1.0 + 1.0 / 9.0) / 2.0
_C3 = _C2 * (2.0 + 1.0 / 9.0) / 3.0
_C4 = _C3 * (3.0 + 1.0 / 9.0) / 4.0
_C5 = _C4 * (4.0 + 1.0 / 9.0) / 5.0
#: Below this deflection [m] the contact force is 0: d^(10/9) < 2^-1021 is not a normal float64.
HERTZ_TINY = 2.0**-919
#: The exponent the fast path serves (cylindrical rollers, the default); any other takes exp/log.
LINE_CONTACT_EXPONENT = 10.0 / 9.0


@njit(cache=True, inline="always")
def hertz_seed(d):
    """z_0 ≈ d^(−1/9) from the bits of a normal d > 0, within [−3.2 %, +2.9 %] (see _SEED_OFFSET)."""
    return _bits_float(np.int64(_SEED_OFFSET - float(_float_bits(d)) * (1.0 / 9.0)))


@njit(cache=True, inline="always")
def pow_10_9(d):
    """d^(10/9) for d > 0 without exp/log: two steps of a sixth-order iteration for z = d^(-1/9).

    With r = 1 − d z^9, the step z ← z (1 + c_1 r + … + c_5 r^5) maps r to
    r' = 1 − (1 − r)(Σ c_k r^k)^9 ≈ 0.21 r^6: from the seed's |r| ≤ 0.29 to
    |r| ≤ 1.2e-4, then to below 1e-24, so the result carries only rounding
    (≤ 3e-15 relative over the whole range where d^(10/9) is a normal number,
    HERTZ_TINY ≤ d ≤ 2^921; ``tests/physics/test_kernel_fast.py`` checks the
    bounds). Branch-free, so the roller loop vectorises. Returns 0 for
    d < HERTZ_TINY (and for d ≤ 0 or NaN).
    """
    ok = d >= HERTZ_TINY
    x = d if ok else 1.0
    z = hertz_seed(x)
    for _ in range(2):
        z2 = z * z
        z4 = z2 * z2
        r = 1.0 - x * (z4 * z4 * z)
        z = z + z * (r * (_C1 + r * (_C2 + r * (_C3 + r * (_C4 + r * _C5)))))
    z2 = z * z
    z4 = z2 * z2
    return x * (x * (z4 * z4)) if ok else 0.0


# numba's cache of the functions above follows the sources of every kernel module, not this one's alone
share_cache_stamp(globals())

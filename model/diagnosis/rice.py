"""The Rice log-likelihood of the fault lines, compiled: the causes' posterior spends most of its time here.

A diagnosis without its power weighs about 1.5 million Rice terms (30 000 template points × 7 quadrature
nodes × 7 lines); evaluated with numpy each term costs about 40 ns, 25 of them in ``scipy.special.i0e``
and the rest in temporaries. Here each row is one fused loop, and log I₀(x) e^(−x) is a piecewise
polynomial made at import from scipy's own ``i0e`` (Chebyshev interpolation of degree 8 on segments of
x of width 0.25 up to x = 8, and of u = 8/x of width 0.125 beyond, where log I₀ e^(−x) + ½ log x is
smooth in u), within 1e-14 of it over the whole range (tests/diagnosis/test_rice.py), evaluated a block of
rows at a time so that the polynomial pieces vectorise.

Imported by :func:`model.diagnosis.causes.rice_log_likelihood` on first use (its pieces are made then,
a few milliseconds).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numba import njit
from numpy.polynomial import chebyshev
from scipy import special

#: Where the near polynomial pieces end and the far ones (in u = X_SPLIT / x) begin [-].
X_SPLIT = 8.0
#: Segment widths: in x below X_SPLIT, in u above it; the pieces' degree.
NEAR_WIDTH = 0.25
FAR_WIDTH = 0.125
DEGREE = 8


def _pieces(f: Callable[[np.ndarray], np.ndarray], width: float, count: int) -> np.ndarray:
    """Power-basis coefficients (in the local t ∈ [−1, 1], lowest first) of ``f`` on ``count`` segments."""
    nodes = chebyshev.chebpts1(DEGREE + 1)  # interpolation at the Chebyshev points of the first kind
    rows = []
    for i in range(count):
        values = f(i * width + (nodes + 1.0) * width / 2.0)
        rows.append(chebyshev.cheb2poly(chebyshev.chebfit(nodes, values, DEGREE)))
    return np.ascontiguousarray(rows, dtype=float)


def _far(u: np.ndarray) -> np.ndarray:
    x = X_SPLIT / np.maximum(u, 1e-300)
    return np.log(special.i0e(x)) + 0.5 * np.log(x)


NEAR = _pieces(lambda x: np.log(special.i0e(x)), NEAR_WIDTH, int(round(X_SPLIT / NEAR_WIDTH)))
FAR = _pieces(_far, FAR_WIDTH, int(round(1.0 / FAR_WIDTH)))
#: Both, one table: rows 0.. of NEAR, then FAR's.
PIECES = np.ascontiguousarray(np.concatenate([NEAR, FAR]))
#: Rows of the likelihood evaluated per pass (a block of their x values fits in the L1/L2 caches).
BLOCK_ROWS = 64


@njit(cache=True, inline="always")
def _estrin8(c: np.ndarray, i: int, t: float) -> float:
    """c[i, 0] + c[i, 1] t + … + c[i, 8] t⁸ by Estrin's scheme (short dependency chains)."""
    t2 = t * t
    t4 = t2 * t2
    q0 = (c[i, 0] + c[i, 1] * t) + (c[i, 2] + c[i, 3] * t) * t2
    q1 = (c[i, 4] + c[i, 5] * t) + (c[i, 6] + c[i, 7] * t) * t2
    return q0 + (q1 + c[i, 8] * t4) * t4


@njit(cache=True)
def log_i0e(xs: np.ndarray, pieces: np.ndarray, out: np.ndarray) -> None:
    """log(I₀(x) e^(−x)) for each x ≥ 0 of ``xs`` into ``out``, from ``pieces`` (:data:`PIECES`).

    Branch-free selects in the first loop let the compiler vectorise it; the far pieces' −½ log x is added in
    a second loop, over the (few) x beyond the split."""
    near = int(round(X_SPLIT / NEAR_WIDTH))
    far_last = pieces.shape[0] - near - 1
    for j in range(xs.size):
        x = xs[j]
        beyond = x >= X_SPLIT
        s = (X_SPLIT / FAR_WIDTH) / x if beyond else x * (1.0 / NEAR_WIDTH)
        i = min(int(s), far_last) if beyond else int(s)
        out[j] = _estrin8(pieces, near + i if beyond else i, 2.0 * (s - i) - 1.0)
    for j in range(xs.size):
        if xs[j] >= X_SPLIT:
            out[j] -= 0.5 * np.log(xs[j])


@njit(cache=True)
def rice_rows(
    observed: np.ndarray,
    expected: np.ndarray,
    noise2: np.ndarray,
    scales: np.ndarray,
    log_weights: np.ndarray,
    per_line2: float,
    pieces: np.ndarray,
    out: np.ndarray,
) -> None:
    """log p(observed | row) for each row of ``expected`` (rows, K) into ``out`` (docs/severity-notes.md,
    § The likelihood): each line a_k Rice about c ν_k with scale² s_k² = ``noise2``_k + ``per_line2`` (c ν_k)²,
    the common scale c = ``scales``_q integrated with the log quadrature weights ``log_weights``_q."""
    rows, lines = expected.shape
    nodes = scales.size
    log_a = np.log(observed)
    a2 = observed * observed
    terms = nodes * lines
    xs = np.empty(BLOCK_ROWS * terms)
    base = np.empty(BLOCK_ROWS * terms)
    bessel = np.empty(BLOCK_ROWS * terms)
    for r0 in range(0, rows, BLOCK_ROWS):
        n = min(BLOCK_ROWS, rows - r0)
        # every term but the Bessel function's, and the Bessel function's argument x
        for r in range(n):
            for q in range(nodes):
                for k in range(lines):
                    j = (r * nodes + q) * lines + k
                    nu = scales[q] * expected[r0 + r, k]
                    s2 = noise2[k] + per_line2 * nu * nu
                    inv = 1.0 / s2
                    x = observed[k] * nu * inv
                    xs[j] = x
                    base[j] = log_a[k] - np.log(s2) - 0.5 * (a2[k] + nu * nu) * inv + x
        log_i0e(xs[: n * terms], pieces, bessel)
        # each node's sum over the lines, then the quadrature over the nodes (log-sum-exp)
        for r in range(n):
            peak = -np.inf
            for q in range(nodes):
                acc = log_weights[q]
                for k in range(lines):
                    j = (r * nodes + q) * lines + k
                    acc += base[j] + bessel[j]
                xs[q] = acc  # the row's node sums (xs is free again)
                peak = max(peak, acc)
            total = 0.0
            for q in range(nodes):
                total += np.exp(xs[q] - peak)
            out[r0 + r] = peak + np.log(total)

"""Small numerical helpers of the diagnosis: a log-sum-exp without scipy's per-call overhead.

``scipy.special.logsumexp`` checks and converts its input through the array API on every call, some 0.15-0.3 ms;
the causes' posterior calls it a few dozen times per record. This one is the same arithmetic (the largest term
taken out) on plain numpy arrays; it took 18 % off a one-bank severity step (docs/benchmarks.md, "The severity
step").
"""

from __future__ import annotations

from typing import Any

import numpy as np


def logsumexp(values: Any, axis: int | None = None) -> Any:
    """log Σ e^values over ``axis`` (all of them when None: a numpy float), the largest term taken out so that
    nothing overflows; −inf where every term is −inf or there is none."""
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return np.float64(-np.inf) if axis is None else np.full(np.delete(a.shape, axis), -np.inf)
    peak = np.max(a, axis=axis, keepdims=True)
    peak = np.where(np.isfinite(peak), peak, 0.0)
    with np.errstate(divide="ignore"):
        out = np.log(np.sum(np.exp(a - peak), axis=axis, keepdims=True)) + peak
    if axis is None:
        return np.float64(out.reshape(()))
    return np.squeeze(out, axis=axis)

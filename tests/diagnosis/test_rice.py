"""The compiled Rice log-likelihood against the plain numpy formula it replaced, and its log I₀ e^(−x) against
scipy's over the whole range of x."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import special, stats

from model.diagnosis import causes, rice


def _reference(observed, expected, noise_scale, common, per_line, nodes=7):
    """The numpy form: every (row, node, line) term at once, scipy's i0e, then the quadrature."""
    z, w = np.polynomial.hermite_e.hermegauss(nodes)
    w = w / w.sum()
    a = observed[None, None, :]
    nu = np.exp(common * z)[None, :, None] * expected[:, None, :]
    s2 = noise_scale[None, None, :] ** 2 + (per_line * nu) ** 2
    x = a * nu / s2
    log_p = (np.log(a) - np.log(s2) - (a**2 + nu**2) / (2 * s2) + np.log(special.i0e(x)) + x).sum(axis=2)
    peak = log_p.max(axis=1, keepdims=True)
    return (peak + np.log(np.exp(log_p - peak) @ w[:, None]))[:, 0]


def _log_i0e(x):
    out = np.empty_like(x)
    rice.log_i0e(np.ascontiguousarray(x, dtype=float), rice.PIECES, out)
    return out


def test_log_i0e_is_scipys_over_the_whole_range():
    """Both sides of the split at x = 8, every segment boundary, and far out (x up to 1e12)."""
    x = np.concatenate(
        [
            np.linspace(0.0, rice.X_SPLIT, 4001),
            np.arange(0.0, rice.X_SPLIT + 1e-9, rice.NEAR_WIDTH),
            rice.X_SPLIT / np.arange(rice.FAR_WIDTH, 1.0 + 1e-9, rice.FAR_WIDTH),
            np.geomspace(1e-12, 1e12, 4001),
            [rice.X_SPLIT * (1 - 1e-15), rice.X_SPLIT],
        ]
    )
    assert np.max(np.abs(_log_i0e(x) - np.log(special.i0e(x)))) < 1e-13


def test_the_rice_density_is_scipys():
    """One line, no model error, one quadrature node: the Rice density of scipy.stats (b = ν/σ, scale σ)."""
    sigma, nu = 0.7, np.array([0.0, 0.3, 1.0, 2.5, 9.0])
    a = 1.3
    got = causes.rice_log_likelihood(np.array([a]), nu[:, None], np.array([sigma]), 0.0, 0.0, nodes=1)
    assert got == pytest.approx(stats.rice(nu / sigma, scale=sigma).logpdf(a), abs=1e-12)


@pytest.mark.parametrize("snr", [0.3, 3.0, 30.0, 3000.0])
def test_the_compiled_likelihood_is_the_numpy_formula(snr):
    """Lines at and far above the noise (x from about 0 to beyond 1e4), expected rows on both sides of the
    observed, including rows at zero."""
    rng = np.random.default_rng(int(snr * 10))
    k = 7
    noise = rng.uniform(0.5, 2.0, k)
    observed = snr * noise * rng.uniform(0.5, 1.5, k)
    expected = observed[None, :] * np.exp(rng.normal(0.0, 1.0, (500, k)))
    expected[:5] = 0.0
    got = causes.rice_log_likelihood(observed, expected, noise, 0.2, 0.15)
    want = _reference(observed, expected, noise, 0.2, 0.15)
    assert np.max(np.abs(got - want) / np.maximum(1.0, np.abs(want))) < 1e-10

"""Distances → CDF → exact constrained Bézier fit."""

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter1d
from scipy.optimize import minimize

from jaxrisk.train.targets import (
    _constraints,
    bernstein_matrix,
    closest_cdf,
    distance_cdf,
    fit_bezier,
    kkt_residuals,
    trajectory_cdf,
)


def reference_cdf(d, max_d, bins=100):
    """Independent NumPy reference: explicit bin loop, beyond-D mass kept in the total."""
    d = np.asarray(d, float)
    d = d[np.isfinite(d)]
    hist = np.zeros(bins)
    for x in d:
        if x <= max_d:
            hist[min(int(max(x, 0) / max_d * bins), bins - 1)] += 1
    s = gaussian_filter1d(hist, 1.0, mode="nearest")
    s *= hist.sum() / s.sum() if s.sum() else 0
    return np.cumsum(s) / len(d)


def test_cdf_matches_reference_with_mass_beyond_max_distance(rng):
    d = np.concatenate([rng.uniform(0, 0.5, 40), rng.uniform(0.6, 2.0, 10), [np.nan, np.nan]])
    cdf = distance_cdf(d, 0.5)
    np.testing.assert_allclose(cdf, reference_cdf(d, 0.5), atol=1e-12)
    assert np.isclose(cdf[-1], 40 / 50)  # 10 of 50 finite distances lie beyond D
    assert np.all(np.diff(cdf) >= -1e-15)


def test_cdf_of_nothing_and_of_only_far_distances():
    assert distance_cdf(np.array([np.nan]), 0.5) is None
    assert distance_cdf(np.array([]), 0.5) is None
    far = distance_cdf(np.array([0.7, 0.9]), 0.5)
    assert np.all(far == 0.0)


def test_closest_approach_cdf_is_the_smoothed_step_at_the_minimum(rng):
    d = np.concatenate([rng.uniform(0.2, 1.5, 30), [0.1234, np.nan]])
    rng.shuffle(d)
    cdf = closest_cdf(d, 0.5)
    np.testing.assert_allclose(cdf, reference_cdf([0.1234], 0.5), atol=1e-12)
    edges = np.linspace(0, 0.5, 101)[1:]
    assert np.all(cdf[edges < 0.1234 - 0.015] < 1e-3) and np.all(
        cdf[edges > 0.1234 + 0.015] > 0.999
    )
    np.testing.assert_allclose(trajectory_cdf(d, 0.5, "closest"), cdf)
    np.testing.assert_allclose(trajectory_cdf(d, 0.5, "frames"), distance_cdf(d, 0.5))
    assert closest_cdf(np.array([np.nan]), 0.5) is None
    assert np.all(closest_cdf(np.array([0.7, 0.6]), 0.5) == 0.0)  # never within D
    with pytest.raises(ValueError, match="target"):
        trajectory_cdf(d, 0.5, "mean")


def slsqp(y, n):
    """An independent solver of the same problem (SciPy SLSQP, tight tolerance)."""
    b = bernstein_matrix(len(y), n)
    g, h = _constraints(n)
    res = minimize(
        lambda c: np.sum((b @ c - y) ** 2),
        np.linspace(0.1, 0.9, n),
        jac=lambda c: 2 * b.T @ (b @ c - y),
        method="SLSQP",
        constraints=[dict(type="ineq", fun=lambda c: h - g @ c, jac=lambda c: -g)],
        options=dict(ftol=1e-15, maxiter=1000),
    )
    return res.fun


@pytest.mark.parametrize("case", range(8))
def test_fit_is_optimal_feasible_and_agrees_with_slsqp(rng, case):
    n = 10
    if case == 0:
        y = np.ones(100)  # safe at any distance
    elif case == 1:
        y = np.zeros(100)
    elif case == 2:  # non-monotone noisy data forces active constraints
        y = np.clip(np.linspace(0, 1.2, 100) + 0.2 * rng.normal(size=100), -0.2, 1.3)
    else:
        d = rng.gamma(rng.uniform(1, 4), rng.uniform(0.03, 0.2), size=int(rng.integers(5, 60)))
        y = distance_cdf(d, 0.5)
    fit = fit_bezier(y, n)
    kkt = kkt_residuals(fit, y)
    assert all(v < 1e-9 for v in kkt.values()), kkt
    c = fit.ctrl
    assert c[0] >= -1e-12 and c[-1] <= 1 + 1e-12 and np.all(np.diff(c) >= -1e-12)
    assert fit.objective <= slsqp(y, n) + 1e-6
    assert abs(fit.objective - slsqp(y, n)) < 1e-6

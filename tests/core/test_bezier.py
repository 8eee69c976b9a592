"""Bernstein evaluation and the α-crossing against float64 NumPy references."""

import jax
import numpy as np
import pytest

from jaxrisk.core.bezier import bernstein_basis, bezier_cdf
from jaxrisk.core.likelihood import monotone
from jaxrisk.core.posterior import viability_at
from jaxrisk.maps.radius import Crossing, radius_at
from tests.helpers import np_bezier, np_viability


def random_ctrl(rng, shape, n):
    return np.asarray(monotone(rng.normal(size=(*shape, n)).astype(np.float32)), np.float64)


@pytest.mark.parametrize("n", [2, 5, 10, 17])
def test_bernstein_matches_reference_for_any_n(rng, n):
    ctrl = random_ctrl(rng, (3, 4), n)
    d = rng.uniform(-0.1, 0.8, size=(3, 4))  # includes d < 0 and d > D
    got = np.asarray(bezier_cdf(ctrl.astype(np.float32), d.astype(np.float32), 0.5))
    np.testing.assert_allclose(got, np_bezier(ctrl, d, 0.5), rtol=0, atol=2e-6)


def test_basis_is_a_partition_of_unity_and_ends_at_control_values(rng):
    t = np.linspace(0, 1, 101, dtype=np.float32)
    np.testing.assert_allclose(np.asarray(bernstein_basis(t, 10)).sum(-1), 1.0, atol=1e-6)
    ctrl = random_ctrl(rng, (5,), 10).astype(np.float32)
    assert np.allclose(bezier_cdf(ctrl, np.zeros(5, np.float32), 0.5), ctrl[:, 0], atol=1e-7)
    # beyond D the curve stays at the last control value
    far = np.full(5, 3.0, np.float32)
    assert np.allclose(bezier_cdf(ctrl, far, 0.5), ctrl[:, -1], atol=1e-7)


def brute_force_radius(ctrl, h, alpha, max_d, modulation, lam, hi=60.0, steps=2_000_001):
    """Dense float64 scan: smallest grid distance with v ≥ α (grid step = hi / (steps − 1))."""
    d = np.linspace(0.0, hi, steps)
    v = np_viability(ctrl[None, :], h, d, max_d, modulation, lam)
    above = np.nonzero(v >= alpha)[0]
    return np.inf if len(above) == 0 else d[above[0]]


@pytest.mark.slow  # a dense scan per modulation
@pytest.mark.parametrize("modulation", ["exp", "gauss"])
def test_radius_matches_dense_scan(rng, modulation):
    ctrl = random_ctrl(rng, (12,), 10)
    h = rng.uniform(0, 1, size=12)
    h[0] = 1.0
    alpha = 0.3
    radius, status = jax.jit(radius_at, static_argnums=(1, 2, 4, 5))(
        ctrl.astype(np.float32), alpha, 0.5, h.astype(np.float32), modulation, 0.5
    )
    radius, status = np.asarray(radius), np.asarray(status)
    step = 60.0 / 2_000_000
    for i in range(12):
        ref = brute_force_radius(ctrl[i], h[i], alpha, 0.5, modulation, 0.5)
        if np.isinf(ref):
            assert status[i] == Crossing.NEVER and np.isinf(radius[i])
        elif ref == 0.0:
            assert status[i] == Crossing.AT_ZERO and radius[i] == 0.0
        else:
            assert status[i] == Crossing.CROSSES
            # the scan's answer is the first grid point at or past the true crossing
            assert ref - step - 1e-5 <= radius[i] <= ref + 1e-5, (i, radius[i], ref)


def test_radius_edge_cases_are_explicit():
    n = 10
    flat_low = np.full((1, n), 0.05, np.float32)  # never reaches α = 0.1
    high = np.linspace(0.5, 0.9, n, dtype=np.float32)[None]  # v(0) = 0.5 ≥ α at h = 1
    r, s = radius_at(np.concatenate([flat_low, high]), 0.1, 0.5, prior=1.0)
    assert s.tolist() == [Crossing.NEVER, Crossing.AT_ZERO]
    assert np.isinf(r[0]) and r[1] == 0.0


def test_radius_beyond_max_distance_solved_in_closed_form():
    # g reaches 0.9 only at D; with h = 0 the prior keeps v < α until λ d is large.
    ctrl = np.linspace(0.01, 0.9, 10, dtype=np.float32)[None]
    r, s = radius_at(ctrl, 0.5, 0.5, prior=0.0, modulation="exp", lam=0.5)
    # 0.9 (1 − e^{−0.5 d}) = 0.5  ⇒  d = −2 ln(1 − 5/9)
    assert s[0] == Crossing.CROSSES
    np.testing.assert_allclose(r[0], -2 * np.log(1 - 5 / 9), rtol=1e-5)
    v = viability_at(ctrl, np.zeros(1, np.float32), r, 0.5, "exp", 0.5)
    np.testing.assert_allclose(v, 0.5, atol=1e-5)


def test_vmapped_bezier_feeding_elementwise_ops_is_right(rng):
    # jax 0.10.2's XLA CPU miscompiled the stacked-basis form of this (values off by up to
    # 0.7 from row 18 of a [100, 1760] batch on); the written-out sum is right.
    pts = rng.normal(size=(1760, 3)).astype(np.float32)
    ctrl = np.sort(rng.uniform(size=(1760, 10)), -1).astype(np.float32)
    x = rng.normal(size=(100, 3)).astype(np.float32)

    def one(p):
        d = np.float32(1) * jax.numpy.linalg.norm(pts - p, axis=-1)
        return bezier_cdf(ctrl, d, 0.5) * d

    got = np.asarray(jax.jit(jax.vmap(one))(x))
    d = np.linalg.norm(pts.astype(np.float64) - x[:, None].astype(np.float64), axis=-1)
    np.testing.assert_allclose(got, np_bezier(ctrl, d, 0.5) * d, rtol=0, atol=1e-5)

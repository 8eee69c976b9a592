"""Distance, viability and risk: NumPy references and the paper's consistency properties."""

import jax
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxrisk.core.geometry import valid_depth
from jaxrisk.core.likelihood import monotone
from jaxrisk.core.posterior import pixel_distance, risk, viability_at
from tests.helpers import np_viability


def test_euclidean_distance_matches_back_projection(rng):
    depth = rng.uniform(0.3, 2.0, size=(6, 9)).astype(np.float32)
    k = np.array([50.0, 40.0, 4.5, 2.5], np.float32)
    pos = np.array([0.1, -0.2, 0.8], np.float32)
    v, u = np.mgrid[0:6, 0:9].astype(np.float64)
    z = depth.astype(np.float64)
    pts = np.stack([(u - 4.5) * z / 50.0, (v - 2.5) * z / 40.0, z], -1)
    ref = np.linalg.norm(pts - pos, axis=-1)
    np.testing.assert_allclose(
        np.asarray(pixel_distance(depth, k, pos, "euclidean")), ref, rtol=1e-6
    )
    assert np.array_equal(np.asarray(pixel_distance(depth, k, None, "depth")), depth)
    with pytest.raises(ValueError, match=r"distance must be one of \(.euclidean., .depth.\)"):
        pixel_distance(depth, k, pos, "manhattan")


def test_valid_depth():
    d = np.array([1.0, 0.0, -1.0, np.nan, np.inf, 0.5], np.float32)
    assert np.asarray(valid_depth(d)).tolist() == [True, False, False, False, False, True]
    mask = np.array([True, True, True, True, True, False])
    assert np.asarray(valid_depth(d, mask)).tolist() == [True] + [False] * 5


@pytest.mark.parametrize("modulation", ["exp", "gauss"])
def test_viability_matches_reference(rng, modulation):
    ctrl = np.asarray(monotone(rng.normal(size=(50, 10)).astype(np.float32)))
    h = rng.uniform(size=50).astype(np.float32)
    d = rng.uniform(0, 3, size=50).astype(np.float32)
    got = np.asarray(viability_at(ctrl, h, d, 0.5, modulation, 0.5))
    ref = np_viability(
        ctrl.astype(np.float64), h.astype(np.float64), d.astype(np.float64), 0.5, modulation, 0.5
    )
    np.testing.assert_allclose(got, ref, rtol=0, atol=2e-6)
    np.testing.assert_allclose(np.asarray(risk(got)), 1 - ref, atol=2e-6)


_curve = jax.jit(lambda z, h, d: viability_at(monotone(z), h, d, 0.5, "exp", 0.5))
_curve_gauss = jax.jit(lambda z, h, d: viability_at(monotone(z), h, d, 0.5, "gauss", 0.5))
_D = np.linspace(0.0, 4.0, 257, dtype=np.float32)


@settings(max_examples=60, deadline=None)
@given(
    z=st.lists(st.floats(-8, 8, width=32), min_size=10, max_size=10),
    h=st.floats(0.0, 1.0, width=32),
    gauss=st.booleans(),
)
def test_risk_non_increasing_in_distance_and_in_unit_interval(z, h, gauss):
    """Paper's theorem: for fixed context v is non-decreasing (r non-increasing) in d."""
    f = _curve_gauss if gauss else _curve
    v = np.asarray(f(np.asarray(z, np.float32), np.float32(h), _D))
    assert np.all((v >= 0) & (v <= 1))
    assert np.all(np.diff(v) >= -1e-6)
    r = 1 - v
    assert np.all(np.diff(r) <= 1e-6)

"""The per-pixel stage in the planes layout equals the per-pixel-vector layout it replaced
(and, through tests/core/test_scorer.py, the float64 references)."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxrisk.core.bezier import bezier_cdf
from jaxrisk.core.geometry import back_project
from jaxrisk.core.posterior import pixel_distance, point_distance
from jaxrisk.core.stages import (
    Fields,
    bilinear,
    bilinear_planes,
    grid_to_pixels,
    interpolation_matrix,
    planes_of,
    planes_to_pixels,
)


def _reference_bilinear(x: np.ndarray, height: int, width: int) -> np.ndarray:
    """float64 half-pixel bilinear of planes ``[..., h, w]``, by the definition."""
    h, w = x.shape[-2:]

    def taps(out, size):
        s = np.clip((np.arange(out) + 0.5) * size / out - 0.5, 0, size - 1)
        lo = np.floor(s).astype(int)
        return lo, np.minimum(lo + 1, size - 1), s - lo

    ylo, yhi, wy = taps(height, h)
    xlo, xhi, wx = taps(width, w)
    x = x.astype(np.float64)
    rows = x[..., ylo, :] * (1 - wy)[:, None] + x[..., yhi, :] * wy[:, None]
    return rows[..., xlo] * (1 - wx) + rows[..., xhi] * wx


@pytest.mark.parametrize("size", [(64, 112), (50, 130), (4, 7), (9, 3)])
def test_bilinear_planes_is_bilinear(size):
    x = np.random.default_rng(0).uniform(size=(2, 3, 4, 7)).astype(np.float32)
    got = np.asarray(bilinear_planes(x, *size))
    np.testing.assert_allclose(got, _reference_bilinear(x, *size), atol=3e-7)
    old = bilinear(jnp.moveaxis(jnp.asarray(x), (2, 3), (0, 1)), *size)
    np.testing.assert_allclose(got, np.moveaxis(np.asarray(old), (0, 1), (2, 3)), atol=3e-7)
    m = interpolation_matrix(size[0], 4)
    assert m.shape == (size[0], 4) and np.allclose(m.sum(1), 1.0)
    assert ((m > 0).sum(1) <= 2).all()


def test_bezier_planes_equal_vectors():
    rng = np.random.default_rng(1)
    ctrl = np.sort(rng.uniform(size=(5, 6, 10)), -1).astype(np.float32)
    d = rng.uniform(0, 0.7, (5, 6)).astype(np.float32)
    a = bezier_cdf(jnp.asarray(ctrl), jnp.asarray(d), 0.5)
    b = bezier_cdf(jnp.asarray(np.moveaxis(ctrl, -1, 0)), jnp.asarray(d), 0.5, axis=0)
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    with pytest.raises(ValueError, match="axis must be 0 or -1"):
        bezier_cdf(jnp.asarray(ctrl), jnp.asarray(d), 0.5, axis=1)


def test_pixel_distance_written_out_equals_back_projection():
    rng = np.random.default_rng(2)
    depth = jnp.asarray(rng.uniform(0.2, 3.0, (24, 32)), jnp.float32)
    k = jnp.asarray([30.0, 31.0, 16.0, 12.0])
    pos = jnp.asarray([0.1, -0.2, 0.9], jnp.float32)
    got = pixel_distance(depth, k, pos)
    want = point_distance(back_project(depth, k), pos)
    np.testing.assert_array_equal(np.asarray(got), np.asarray(want))
    np.testing.assert_array_equal(np.asarray(pixel_distance(depth, k, pos, "depth")), depth)


def test_planes_to_pixels_equal_grid_to_pixels():
    rng = np.random.default_rng(3)
    h, w, m, n = 3, 5, 2, 4
    cells = Fields(
        jnp.asarray(np.sort(rng.uniform(size=(h, w, m, n)), -1), jnp.float32),
        jnp.asarray(rng.uniform(size=(h, w, m)), jnp.float32),
        jnp.asarray(rng.integers(-1, 5, (h, w, m)), jnp.int32),
        jnp.asarray(rng.integers(-1, 9, (h, w)), jnp.int32),
    )
    old = grid_to_pixels(cells, 48, 80)
    new = planes_to_pixels(planes_of(cells), 48, 80)
    np.testing.assert_allclose(new.ctrl, np.moveaxis(np.asarray(old.ctrl), (2, 3), (0, 1)),
                               atol=3e-7)  # fmt: skip
    np.testing.assert_allclose(new.prior, np.moveaxis(np.asarray(old.prior), 2, 0), atol=3e-7)
    np.testing.assert_array_equal(new.reason, np.moveaxis(np.asarray(old.reason), 2, 0))
    np.testing.assert_array_equal(new.category, old.category)

"""Each scoring stage alone against a float64 reference.

- ``cell_fields``: the PyTorch twin of the network in float64 and the NumPy prior;
- ``grid_to_pixels``: torch's ``interpolate`` (bilinear, ``align_corners=False``, and
  ``nearest-exact`` for ids);
- ``pixel_fields``: torch-interpolated, re-normalised features through the same references;
- ``posterior``: NumPy float64 back-projection, Bernstein CDF and attenuated prior.
"""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxrisk import ScoreConfig
from jaxrisk.core.inputs import HeldObjects
from jaxrisk.core.posterior import posterior
from jaxrisk.core.prior import PriorConfig
from jaxrisk.core.stages import Fields, cell_fields, grid_to_pixels, pixel_fields
from tests.core.test_bezier import np_bezier
from tests.helpers import unit
from tests.scorer_reference import _up, reference_cells

CFG = ScoreConfig(prior=PriorConfig(mode="expected", tau=0.5), pairs_per_chunk=8)


@pytest.fixture(scope="module")
def grid(bundle):
    rng = np.random.default_rng(21)
    cents = np.asarray(bundle.object_lut.centroids)
    g = cents[rng.integers(0, len(cents), size=(2, 3, 4))] + 0.35 * rng.normal(size=(2, 3, 4, 32))
    g[0, 0, 0] = 5 * rng.normal(size=32)  # far from every centroid: unknown
    return g.astype(np.float32)


@pytest.fixture(scope="module")
def held(bundle):
    from jaxrisk import held_objects

    return held_objects(bundle, ["solo cup", "knife"])


def test_cell_fields(bundle, held, grid):
    cells = unit(grid.reshape(-1, 32).astype(np.float64))
    got = cell_fields(bundle, held, cells.astype(np.float32), CFG)
    ctrl, h, why, cat = reference_cells(bundle, held, cells, CFG)
    np.testing.assert_allclose(np.asarray(got.ctrl), ctrl, rtol=0, atol=2e-6)
    np.testing.assert_allclose(np.asarray(got.prior), h, rtol=0, atol=2e-6)
    np.testing.assert_array_equal(np.asarray(got.reason), why)
    np.testing.assert_array_equal(np.asarray(got.category), cat)
    assert (cat == -1).any() and (cat >= 0).any()


def test_grid_to_pixels_bilinear_and_pixel_centre_ids():
    rng = np.random.default_rng(22)
    h, w, m, n = 3, 5, 2, 4
    fields = Fields(
        rng.uniform(size=(h, w, m, n)).astype(np.float32),
        rng.uniform(size=(h, w, m)).astype(np.float32),
        rng.integers(-1, 3, size=(h, w, m)).astype(np.int32),
        rng.integers(-1, 6, size=(h, w)).astype(np.int32),
    )
    for height, width in [(9, 15), (7, 11), (10, 13), (3, 5)]:  # integer and other ratios
        px = grid_to_pixels(fields, height, width)
        np.testing.assert_allclose(
            np.asarray(px.ctrl), _up(fields.ctrl, height, width, "bilinear"), atol=1e-6
        )
        np.testing.assert_allclose(
            np.asarray(px.prior), _up(fields.prior, height, width, "bilinear"), atol=1e-6
        )
        for name in ("reason", "category"):
            want = _up(getattr(fields, name).astype(np.float64), height, width, "nearest-exact")
            np.testing.assert_array_equal(np.asarray(getattr(px, name)), want)
    # the pixel-centre rule: floor((Y + 0.5)·h/H), here at 10 rows from 3 cells
    rows = np.asarray(grid_to_pixels(fields, 10, 5).category)[:, 0]
    np.testing.assert_array_equal(rows, fields.category[[0, 0, 0, 1, 1, 1, 1, 2, 2, 2], 0])


def test_pixel_fields(bundle, held, grid):
    height, width = 7, 9
    got = pixel_fields(bundle, held, grid, height, width, CFG)
    for f in range(grid.shape[0]):
        feats = unit(_up(grid[f].astype(np.float64), height, width, "bilinear")).reshape(-1, 32)
        ctrl, h, why, cat = reference_cells(bundle, held, feats, CFG)
        np.testing.assert_allclose(
            np.asarray(got.ctrl[f]).reshape(-1, 2, 10), ctrl, rtol=0, atol=2e-6
        )
        np.testing.assert_allclose(np.asarray(got.prior[f]).reshape(-1, 2), h, rtol=0, atol=2e-6)
        np.testing.assert_array_equal(np.asarray(got.category[f]).reshape(-1), cat)


@pytest.mark.parametrize("mode", ["euclidean", "depth"])
@pytest.mark.parametrize("modulation", ["exp", "gauss"])
def test_posterior_stage(mode, modulation):
    rng = np.random.default_rng(23)
    H, W, n, D, lam = 6, 8, 10, 0.5, 0.7
    z = rng.normal(size=(H, W, n))
    ctrl = np.cumsum(np.log1p(np.exp(z)), -1)
    ctrl = (ctrl / (1 + ctrl[..., -1:])).astype(np.float32)
    h = rng.uniform(size=(H, W)).astype(np.float32)
    depth = rng.uniform(0.2, 1.5, size=(H, W)).astype(np.float32)
    depth[0, :3] = [0.0, np.nan, -1.0]
    depth[1, 0] = np.inf
    mask = np.ones((H, W), bool)
    mask[2, 2] = False
    k = np.array([9.0, 8.0, 3.5, 2.5], np.float32)
    pos = np.array([0.05, -0.1, 0.7], np.float32)
    post = posterior(
        ctrl, h, depth, k, pos, mask, max_distance=D, distance=mode, modulation=modulation, lam=lam
    )
    z64 = depth.astype(np.float64)
    ok = np.isfinite(z64) & (z64 > 0) & mask
    v_, u_ = np.mgrid[0:H, 0:W]
    pts = np.stack([(u_ - 3.5) * z64 / 9.0, (v_ - 2.5) * z64 / 8.0, z64], -1)
    d = np.linalg.norm(pts - pos, axis=-1) if mode == "euclidean" else z64
    d = np.where(ok, d, 0.0)
    g = np_bezier(ctrl.astype(np.float64), d, D)
    decay = np.exp(-lam * d) if modulation == "exp" else np.exp(-(d**2))
    att = 1 - decay * (1 - h)
    np.testing.assert_array_equal(np.asarray(post.valid), ok)
    for name, want in [("distance", d), ("likelihood", g), ("attenuated", att)]:
        np.testing.assert_allclose(np.asarray(getattr(post, name))[ok], want[ok], atol=2e-6)
    np.testing.assert_allclose(np.asarray(post.viability)[ok], (g * att)[ok], atol=2e-6)
    np.testing.assert_allclose(np.asarray(post.risk)[ok], 1 - (g * att)[ok], atol=2e-6)
    for name in ("distance", "likelihood", "attenuated", "viability", "risk"):
        assert np.isfinite(np.asarray(getattr(post, name))).all()  # placeholders, never NaN
    gone = posterior(ctrl, h, depth, k, np.full(3, np.nan, np.float32), max_distance=D)
    assert not np.asarray(gone.valid).any() and np.isfinite(np.asarray(gone.risk)).all()


def test_chunks_are_evened_out_and_sized_in_pairs():
    from jaxrisk.core.chunking import chunked
    from jaxrisk.core.stages import cells_per_call

    seen = []

    def f(x):
        seen.append(x.shape[0])
        return x * 2

    x = jnp.arange(1792.0)
    np.testing.assert_array_equal(chunked(f, x, 1024), 2 * x)
    assert seen == [896, 896]  # eval_shape + the loop body: two chunks of 896, no overlap
    np.testing.assert_array_equal(chunked(f, jnp.arange(7.0), 3), 2 * jnp.arange(7.0))
    held = lambda m: HeldObjects(jnp.zeros((m, 4)), jnp.zeros(m, jnp.int32))  # noqa: E731
    assert cells_per_call(ScoreConfig(pairs_per_chunk=2048), held(1)) == 2048
    assert cells_per_call(ScoreConfig(pairs_per_chunk=2048), held(6)) == 341
    assert cells_per_call(ScoreConfig(pairs_per_chunk=4), held(6)) == 1

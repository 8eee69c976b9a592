"""The shortlist search (``ScoreConfig(search="shortlist")``) against float64 NumPy: the
principal directions, the per-frame shortlist, each cell's category and prior, and scores
equal to the exact search wherever a frame's nearest centroids are all shortlisted."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrisk import (
    FrameBatch,
    FrameMean,
    RiskFieldConfig,
    ScoreConfig,
    Scorer,
    held_objects,
    random_bundle,
    score,
)
from jaxrisk.core.prior import ObjectLUT, PriorConfig
from jaxrisk.core.search import blocks_of, search_index, shortlist
from jaxrisk.core.stages import grid_cells

CATEGORIES = ("solo cup", "laptop", "table", "knife", "person", "cereal box", "mug", "bowl")
F, h, w, H, W, C = 3, 5, 6, 20, 24, 32
K = np.array([22.0, 22.0, 12.0, 10.0], np.float32)
SEARCH = dict(search="shortlist", search_dims=8, search_per_block=1, search_pool=2)
# every direction and a block per cell: each cell's own nearest centroid is shortlisted
CLEAN = SEARCH | dict(search_dims=C, search_pool=1)


@pytest.fixture(scope="module")
def bundle():  # 8 categories × 6 centroids = 48, more than a shortlist
    return random_bundle(RiskFieldConfig.tiny(), CATEGORIES, centroids_per_category=6, seed=5)


def frames(bundle, noise, kinds=4, seed=0):
    """``F`` frames of ``h × w`` cells, each cell one of ``kinds`` centroids plus noise."""
    rng = np.random.default_rng(seed)
    cents = np.asarray(bundle.object_lut.centroids)
    out = []
    for _ in range(F):
        pick = rng.choice(len(cents), size=kinds, replace=False)
        cells = cents[pick[rng.integers(0, kinds, size=(h, w))]]
        out.append(cells + noise * rng.normal(size=cells.shape))
    grids = np.asarray(out, np.float32)
    return grids / np.linalg.norm(grids, axis=-1, keepdims=True)


def numpy_shortlist(grid, index, per_block, pool):
    """float64: block sums, approximate cosines, each block's ``per_block`` best."""
    x = np.asarray(grid, np.float64)
    ph, pw = -x.shape[0] % pool, -x.shape[1] % pool
    x = np.pad(x, ((0, ph), (0, pw), (0, 0)))
    blocks = x.reshape(x.shape[0] // pool, pool, x.shape[1] // pool, pool, -1).sum((1, 3))
    blocks = blocks.reshape(-1, x.shape[-1])
    d, p = (np.asarray(a, np.float64) for a in (index.directions, index.projected))
    approx = (blocks @ d) @ p.T  # [B, Q]
    return np.argsort(-approx, axis=-1)[:, :per_block]  # [B, per_block]


def test_directions_span_low_rank_centroids():
    rng = np.random.default_rng(1)
    cents = rng.normal(size=(40, 5)) @ rng.normal(size=(5, C))  # rank 5
    lut = ObjectLUT.create(cents, np.arange(40) % 4, ["a", "b", "c", "d"])
    index = search_index(lut, 8)
    d = np.asarray(index.directions, np.float64)
    np.testing.assert_allclose(d.T @ d, np.eye(8), atol=1e-5)
    # every centroid lies in the directions' span: approximate cosines are exact
    recon = np.asarray(index.projected, np.float64) @ d.T
    np.testing.assert_allclose(recon, np.asarray(lut.centroids), atol=1e-5)
    x = rng.normal(size=(7, C))
    np.testing.assert_allclose(
        (x @ d) @ np.asarray(index.projected).T, x @ np.asarray(lut.centroids).T, atol=1e-4
    )
    full = search_index(lut, C)  # every feature: the identity
    np.testing.assert_array_equal(np.asarray(full.directions), np.eye(C))


def test_blocks_of_cover_ragged_edges():
    x = jnp.asarray(frames(random_bundle(RiskFieldConfig.tiny(), CATEGORIES), 0.3)[0])
    got = np.asarray(blocks_of(x, 2))  # 5 × 6 cells → 3 × 3 blocks, the last row of one cell
    assert got.shape == (9, C)
    edge = np.asarray(x[4, 0:2]).sum(0)
    np.testing.assert_allclose(got[6], edge, atol=1e-6)
    np.testing.assert_allclose(np.asarray(blocks_of(x, 1)), np.asarray(x).reshape(-1, C))


@pytest.mark.parametrize("per_block", [1, 2])
def test_shortlist_equals_numpy(bundle, per_block):
    grids = frames(bundle, 0.6)
    index = search_index(bundle.object_lut, 8)
    for grid in grids:
        idx, repeat = (np.asarray(a) for a in shortlist(jnp.asarray(grid), index, per_block, 2))
        want = numpy_shortlist(grid, index, per_block, 2)
        assert idx.shape == (9 * per_block,)
        np.testing.assert_array_equal(idx, np.sort(want.ravel()))
        np.testing.assert_array_equal(repeat[1:], idx[1:] == idx[:-1])
        assert not repeat[0]


@pytest.mark.parametrize("likelihood", ["centroids", "network"])
def test_cells_search_their_frames_shortlist(bundle, likelihood):
    """Noisy cells: each cell's category, prior and (centroid) curve are those of its nearest
    centroid *on the frame's shortlist* (float64), not of its nearest overall."""
    config = ScoreConfig(likelihood=likelihood, prior=PriorConfig(tau=0.3), **SEARCH)
    grids = frames(bundle, 0.9, kinds=5, seed=2)
    held = held_objects(bundle, names=["solo cup", "knife"])
    got = grid_cells(bundle, held, jnp.asarray(grids), config)
    exact = grid_cells(
        bundle, held, jnp.asarray(grids), dataclasses.replace(config, search="exact")
    )
    index = search_index(bundle.object_lut, 8)
    cents = np.asarray(bundle.object_lut.centroids, np.float64)
    cats = np.asarray(bundle.object_lut.category)
    p_safe = np.asarray(bundle.risk_lut.p_safe, np.float64)
    held_cat = np.asarray(held.category)
    curves = np.asarray(bundle.model.cross(held.features, bundle.object_lut.centroids))
    missed = 0
    for f, grid in enumerate(grids):
        idx = np.unique(numpy_shortlist(grid, index, 1, 2))
        cos = grid.reshape(-1, C).astype(np.float64) @ cents[idx].T  # [N, S]
        near = idx[cos.argmax(-1)]
        known = cos.max(-1) >= 0.3
        want_cat = np.where(known, cats[near], -1).reshape(h, w)
        np.testing.assert_array_equal(np.asarray(got.category[f]), want_cat)
        want_h = np.where(known[:, None], p_safe[held_cat][:, cats[near]].T, 0.5).reshape(h, w, 2)
        np.testing.assert_allclose(np.asarray(got.prior[f]), want_h, atol=1e-6)
        if likelihood == "centroids":
            want = np.moveaxis(curves[:, near], 0, 1).reshape(h, w, 2, -1)
            np.testing.assert_allclose(np.asarray(got.ctrl[f]), want, atol=1e-6)
        else:  # the network's likelihood does not search
            np.testing.assert_allclose(
                np.asarray(got.ctrl[f]), np.asarray(exact.ctrl[f]), atol=1e-6
            )
        overall = (grid.reshape(-1, C) @ cents.T).argmax(-1)
        missed += int(np.sum(overall != near))
    assert missed > 0  # the noise is large enough that the shortlist is an approximation


def test_clean_frames_score_as_exact(bundle):
    """Exact block cosines, one block per cell: every cell's nearest centroid is shortlisted,
    so values and images equal the exact search's — grid and cells, the prior's top-k
    mixture and the centroid likelihood's (up to the weight of mixed centroids no cell
    chose)."""
    grids = frames(bundle, 0.05, kinds=4)[None]  # [1, F, h, w, c]
    rng = np.random.default_rng(3)
    depth = rng.uniform(0.6, 1.2, size=(1, F, H, W)).astype(np.float32)
    pos = rng.uniform(-0.2, 0.2, size=(1, F, 2, 3)).astype(np.float32) + [0, 0, 0.6]
    held = held_objects(bundle, names=["solo cup", "knife"])
    batch = FrameBatch(grids, depth, dataclasses.replace(held, names=()), K, pos)
    prior = PriorConfig(mode="expected", top_k=3, tau=0.5)
    for resolution, outputs in (("grid", "images"), ("cells", "values")):
        base = ScoreConfig(
            resolution=resolution,
            outputs=outputs,
            likelihood="centroids",
            likelihood_top_k=2,
            prior=prior,
        )
        want = score(bundle, batch, base)
        got = score(bundle, batch, dataclasses.replace(base, **CLEAN))
        # the mixtures' second and third centroids may be off the shortlist: their weight
        # is ~e^{-20 · 0.5} (cosine ~0.45 against ~0.96)
        np.testing.assert_allclose(got.frame_values, want.frame_values, atol=1e-4)
        if outputs == "images":
            np.testing.assert_array_equal(got.images.category, want.images.category)
            np.testing.assert_allclose(got.images.risk, want.images.risk, atol=1e-4)


def test_composes_with_jit_vmap_grad(bundle):
    grids = frames(bundle, 0.05)[None]
    depth = np.full((1, F, H, W), 0.9, np.float32)
    pos = np.zeros((1, F, 2, 3), np.float32) + [0.05, 0.0, 0.5]
    held = dataclasses.replace(held_objects(bundle, names=["solo cup", "knife"]), names=())
    config = ScoreConfig(
        resolution="cells", likelihood="centroids", frame_stat=FrameMean(), **CLEAN
    )

    def total(p, cfg):
        return jnp.sum(score(bundle, FrameBatch(grids, depth, held, K, p), cfg).frame_values)

    grad = jax.jit(jax.grad(total), static_argnums=1)(pos, config)
    want = jax.grad(total)(pos, dataclasses.replace(config, search="exact"))
    assert np.all(np.isfinite(grad))
    np.testing.assert_allclose(grad, want, atol=1e-5)
    shifts = jnp.linspace(-0.1, 0.1, 4)[:, None, None, None, None]
    many = jax.vmap(lambda s: total(pos + s, config))(shifts)
    one = [total(pos + s, config) for s in shifts]
    np.testing.assert_allclose(many, one, rtol=1e-5)


def test_scorer_computes_the_index_once(bundle):
    grids = frames(bundle, 0.7, seed=4)[None]
    depth = np.full((1, F, H, W), 0.9, np.float32)
    pos = np.zeros((1, F, 1, 3), np.float32) + [0.0, 0.0, 0.5]
    config = ScoreConfig(resolution="cells", likelihood="centroids", **SEARCH)
    scorer = Scorer(bundle, config)
    held = held_objects(bundle, names=["mug"])
    got = scorer(grids, depth, held, intrinsics=K, held_position=pos)
    index = scorer._index
    assert index is not None and index.dims == 8
    scorer(grids, depth, held, intrinsics=K, held_position=pos)
    assert scorer._index is index
    batch = FrameBatch(grids, depth, dataclasses.replace(held, names=()), K, pos)
    inside = jax.jit(score, static_argnames="config")(bundle, batch, config)  # in-program
    np.testing.assert_allclose(got.frame_values, inside.frame_values, atol=1e-6)


@pytest.mark.parametrize(
    "change, match",
    [
        (dict(search="nearest"), "ScoreConfig.search must be one of"),
        (dict(search="shortlist", resolution="pixel"), "resolution='pixel'"),
        (dict(search="shortlist", search_dims=0), "search_dims must be an int ≥ 1"),
        (dict(search="shortlist", search_pool=1.5), "search_pool must be an int ≥ 1"),
        (dict(search="shortlist", search_per_block=0), "search_per_block must be an int ≥ 1"),
    ],
)
def test_bad_options_name_themselves(change, match):
    with pytest.raises(ValueError, match=match):
        ScoreConfig(**change)


def test_a_shortlist_shorter_than_a_mixture_is_refused(bundle):
    held = held_objects(bundle, names=["mug"])
    config = ScoreConfig(
        search="shortlist", search_pool=4, prior=PriorConfig(mode="expected", top_k=5)
    )
    grids = jnp.asarray(frames(bundle, 0.1)[:, :4, :4])  # one block: one centroid
    with pytest.raises(ValueError, match="lists 1 centroids per frame of 4 × 4 cells"):
        grid_cells(bundle, held, grids, config)


def test_a_centroid_listed_twice_weighs_once(bundle):
    """A shortlist's repeats are masked: the prior's expected mode and the likelihood's
    top-k mixture over a LUT listing centroids twice equal those over each once."""
    from jaxrisk.core.search import frame_lut
    from jaxrisk.core.stages import cell_fields

    config = ScoreConfig(
        likelihood="centroids",
        likelihood_top_k=3,
        likelihood_temperature=5.0,
        prior=PriorConfig(mode="expected", top_k=3, temperature=5.0, tau=0.0),
    )
    held = held_objects(bundle, names=["solo cup", "knife"])
    cells = jnp.asarray(frames(bundle, 0.8, seed=6)[0].reshape(-1, C))
    curves = bundle.model.cross(held.features, bundle.object_lut.centroids)
    once = jnp.arange(0, 48, 3)  # 16 distinct centroids
    twice = jnp.sort(jnp.concatenate([once, once[:10]]))
    repeat = jnp.concatenate([jnp.zeros(1, bool), twice[1:] == twice[:-1]])
    lut = bundle.object_lut
    want = cell_fields(bundle, held, cells, config, None, curves[:, once], frame_lut(lut, once))
    got = cell_fields(
        bundle, held, cells, config, None, curves[:, twice], frame_lut(lut, twice), repeat
    )
    np.testing.assert_allclose(np.asarray(got.prior), np.asarray(want.prior), atol=1e-6)
    np.testing.assert_allclose(np.asarray(got.ctrl), np.asarray(want.ctrl), atol=1e-6)
    np.testing.assert_array_equal(np.asarray(got.category), np.asarray(want.category))
    unmasked = cell_fields(
        bundle, held, cells, config, None, curves[:, twice], frame_lut(lut, twice)
    )
    assert np.abs(np.asarray(unmasked.prior) - np.asarray(want.prior)).max() > 1e-3

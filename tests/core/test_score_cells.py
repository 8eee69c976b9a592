"""Cell-level scoring (``resolution="cells"``) against a float64 NumPy reference of one
point per cell, beside the grid path, invalid input, and inside a user's jit/vmap/grad."""

import dataclasses
from math import comb

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrisk import FrameBatch, FrameMean, FrameQuantile, ScoreConfig, Scorer, held_objects, score
from jaxrisk.core.prior import PriorConfig
from jaxrisk.core.stages import grid_cells, nearest_index
from jaxrisk.core.values import EMPTY_RISK

B, T, h, w, H, W, C = 2, 3, 3, 4, 12, 14, 32
K = np.array([15.0, 13.0, 6.5, 5.5], np.float32)
CELLS = ScoreConfig(resolution="cells", prior=PriorConfig(tau=0.5))


@pytest.fixture(scope="module")
def data(bundle):
    rng = np.random.default_rng(8)
    cents = np.asarray(bundle.object_lut.centroids)
    feats = cents[rng.integers(0, len(cents), size=(B, T, h, w))]
    feats = (feats + 0.3 * rng.normal(size=(B, T, h, w, C))).astype(np.float32)
    yy, xx = np.mgrid[0:H, 0:W]
    depth = np.broadcast_to(0.7 + 0.02 * xx + 0.015 * yy, (B, T, H, W)).astype(np.float32).copy()
    depth += rng.uniform(-0.01, 0.01, size=depth.shape).astype(np.float32)
    depth[0, 1, :4, :5] = np.nan  # a hole: cells with fewer pixels, one with none
    pos = rng.uniform(-0.2, 0.2, size=(B, T, 2, 3)).astype(np.float32)
    pos[..., 2] += 0.6
    held = held_objects(bundle, names=["solo cup", "knife"])
    return dict(features=feats, depth=depth, pos=pos, held=dataclasses.replace(held, names=()))


def batch(data, **change):
    d = data | change
    return FrameBatch(d["features"], d["depth"], d["held"], K, d["pos"])


def reference(bundle, data, config):
    """float64: each cell a point at its valid pixels' mean position, weighted by count."""
    out = np.zeros((B, T, 2))
    rows, cols = nearest_index(H, h), nearest_index(W, w)
    fx, fy, cx, cy = K.astype(np.float64)
    D = float(bundle.model.cfg.max_distance)
    for b in range(B):
        for t in range(T):
            grids = jnp.asarray(data["features"][b, t][None])
            fields = grid_cells(bundle, data["held"], grids, config)
            ctrl = np.asarray(fields.ctrl[0], np.float64)  # [h, w, m, n]
            prior = np.asarray(fields.prior[0], np.float64)
            z = data["depth"][b, t].astype(np.float64)
            v, u = np.mgrid[0:H, 0:W].astype(np.float64)
            xyz = np.stack([(u - cx) * z / fx, (v - cy) * z / fy, z], -1)
            for i in range(2):
                risks, weights = [], []
                for r in range(h):
                    for c in range(w):
                        sel = (rows[:, None] == r) & (cols[None, :] == c) & np.isfinite(z)
                        if not sel.any():
                            continue
                        x = xyz[sel].mean(0)
                        d = np.linalg.norm(x - data["pos"][b, t, i].astype(np.float64))
                        s = min(d / D, 1.0)
                        n = ctrl.shape[-1]
                        g = sum(
                            ctrl[r, c, i, k] * comb(n - 1, k) * s**k * (1 - s) ** (n - 1 - k)
                            for k in range(n)
                        )
                        hp = 1 - np.exp(-config.lam * d) * (1 - prior[r, c, i])
                        risks.append(1 - g * hp)
                        weights.append(int(sel.sum()))
                out[b, t, i] = np.quantile(np.repeat(risks, weights), 0.75)
    return out


@pytest.mark.slow
def test_cells_equal_a_float64_reference_of_one_point_per_cell(bundle, data):
    got = jax.jit(score, static_argnames="config")(bundle, batch(data), CELLS)
    np.testing.assert_allclose(
        np.asarray(got.frame_values), reference(bundle, data, CELLS), atol=2e-5
    )
    assert bool(np.all(got.frame_valid))
    grid = score(bundle, batch(data), dataclasses.replace(CELLS, resolution="grid"))
    gap = np.abs(np.asarray(got.frame_values) - np.asarray(grid.frame_values))
    assert gap.max() < 0.15  # 12 cells against 168 pixels: near the pixel-level value
    assert got.images is None


@pytest.mark.slow
def test_invalid_frames_positions_and_depth_are_never_safer(bundle, data):
    feats, pos, depth = data["features"].copy(), data["pos"].copy(), data["depth"].copy()
    feats[1, 0, 0, 0, 0] = np.nan  # a corrupt frame
    pos[0, 2, 1] = np.nan  # a lost held position
    depth[1, 2] = 0.0  # no valid depth
    got = score(bundle, batch(data, features=feats, pos=pos, depth=depth), CELLS)
    fv, ok = np.asarray(got.frame_values), np.asarray(got.frame_valid)
    for where in ((1, 0, 0), (1, 0, 1), (0, 2, 1), (1, 2, 0), (1, 2, 1)):
        assert fv[where] == EMPTY_RISK and not ok[where], where
    assert np.isfinite(np.asarray(got.trajectory_values)).all()
    with pytest.raises(ValueError, match="values only"):
        ScoreConfig(resolution="cells", outputs="images")


@pytest.mark.slow
def test_inside_a_users_jit_vmap_and_grad(bundle, data):
    cfg = dataclasses.replace(CELLS, frame_stat=FrameMean())

    def total(pos):
        return jnp.sum(score(bundle, batch(data, pos=pos), cfg).trajectory_values)

    g = jax.jit(jax.grad(total))(jnp.asarray(data["pos"]))
    assert g.shape == data["pos"].shape and bool(jnp.all(jnp.isfinite(g)))
    assert float(jnp.abs(g).max()) > 0
    shifted = jnp.stack([jnp.asarray(data["pos"]), jnp.asarray(data["pos"]) + 0.05])
    many = jax.jit(jax.vmap(lambda p: score(bundle, batch(data, pos=p), cfg).frame_values))
    loop = [score(bundle, batch(data, pos=p), cfg).frame_values for p in shifted]
    np.testing.assert_allclose(many(shifted), np.stack(loop), atol=1e-6)


@pytest.mark.slow
def test_cells_with_the_centroid_likelihood_and_depth_distance(bundle, data):
    fast = dataclasses.replace(CELLS, likelihood="centroids", frame_stat=FrameQuantile(0.5))
    got = score(bundle, batch(data), fast)
    assert got.frame_values.shape == (B, T, 2) and bool(np.all(got.frame_valid))
    depth_cfg = dataclasses.replace(CELLS, distance="depth")
    plain = FrameBatch(data["features"], data["depth"], data["held"])
    by_depth = score(bundle, plain, depth_cfg)
    grid = score(bundle, plain, dataclasses.replace(depth_cfg, resolution="grid"))
    assert np.abs(np.asarray(by_depth.frame_values) - np.asarray(grid.frame_values)).max() < 0.15


@pytest.mark.slow
def test_the_scorer_keeps_the_centroid_curves_of_its_held_objects(bundle, data):
    from jaxrisk.core.stages import likelihood_weights, network_constants

    cfg = dataclasses.replace(CELLS, likelihood="centroids")
    scorer = Scorer(bundle, cfg)
    held = data["held"]
    args = dict(intrinsics=K, held_position=data["pos"])
    first = scorer(data["features"], data["depth"], held, **args)
    again = scorer(data["features"], data["depth"], held, **args)
    assert len(scorer._curves) == 1  # computed once for these held objects
    plain = score(bundle, batch(data), cfg)  # computed inside the call
    for got in (first, again):
        np.testing.assert_allclose(got.frame_values, plain.frame_values, atol=1e-6)
    curves = network_constants(bundle, held, cfg, likelihood_weights(bundle, cfg))
    given = score(bundle, batch(data), cfg, curves=curves)
    np.testing.assert_allclose(given.frame_values, plain.frame_values, atol=1e-6)
    knife = held_objects(scorer.bundle, names=["knife", "solo cup"])
    scorer(data["features"], data["depth"], knife, **args)
    assert len(scorer._curves) == 2  # other held objects, other curves


@pytest.mark.slow
def test_fields_passed_in_are_the_ones_scored(bundle, data):
    from jaxrisk.core.score import sound_grids

    frames = jnp.asarray(data["features"]).reshape(B * T, h, w, C)
    feats = data["features"].copy()
    feats[1, 0, 0, 0, 0] = np.nan  # a corrupt frame stays corrupt whatever fields say
    grids, _, _ = sound_grids(jnp.asarray(feats).reshape(B * T, h, w, C), H, W)
    fields = grid_cells(bundle, data["held"], grids, CELLS)
    run = jax.jit(score, static_argnames="config")
    got = run(bundle, batch(data, features=feats), CELLS, fields=fields)
    plain = run(bundle, batch(data, features=feats), CELLS)
    np.testing.assert_allclose(got.frame_values, plain.frame_values, atol=1e-6)
    assert float(got.frame_values[1, 0, 0]) == EMPTY_RISK and not bool(got.frame_valid[1, 0, 0])
    # the fields are the ones scored: another batch's fields give that batch's cells' risk
    other = grid_cells(bundle, data["held"], sound_grids(frames[::-1], H, W)[0], CELLS)
    swapped = run(bundle, batch(data), CELLS, fields=other)
    clean = run(bundle, batch(data), CELLS)
    gap = np.abs(np.asarray(swapped.frame_values) - np.asarray(clean.frame_values))
    assert gap.max() > 1e-3 and np.all(np.isfinite(np.asarray(swapped.frame_values)))
    with pytest.raises(ValueError, match="resolution='cells'"):
        score(bundle, batch(data), dataclasses.replace(CELLS, resolution="grid"), fields=fields)
    short = jax.tree_util.tree_map(lambda x: x[:-1], fields)
    with pytest.raises(ValueError, match=r"fields must hold every frame's cells \[b·t, h, w, m\]"):
        score(bundle, batch(data), CELLS, fields=short)
    with pytest.raises(TypeError, match="fields must be jaxrisk.core.stages.Fields"):
        score(bundle, batch(data), CELLS, fields=dict(ctrl=fields.ctrl))

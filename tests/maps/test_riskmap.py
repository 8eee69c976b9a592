"""The risk map: exactness against the scorer, pooled point sets, gradients, bad input."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrisk import (
    FrameMax,
    FrameMean,
    FrameQuantile,
    PointSet,
    ScoreConfig,
    Scorer,
    build_risk_map,
    held_objects,
    map_trajectory_values,
    score,
)
from jaxrisk.core.geometry import back_project
from jaxrisk.core.prior import PriorConfig
from jaxrisk.core.values import FrameSmoothQuantile, FrameSoftMax
from jaxrisk.maps.query import map_frame_values
from jaxrisk.maps.riskmap import Observation, build_risk_map_unchecked, compact

T, h, w, H, W, C = 1, 3, 4, 10, 13, 32
K = np.array([14.0, 12.0, 5.5, 4.0], np.float32)
CONFIG = ScoreConfig(prior=PriorConfig(tau=0.5))
NAMES = ["solo cup", "knife"]


def rigid(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    pose = np.eye(4, dtype=np.float32)
    pose[:3, :3], pose[:3, 3] = q, rng.uniform(-1, 1, 3)
    return pose


@pytest.fixture(scope="module")
def scene(bundle):
    rng = np.random.default_rng(11)
    cents = np.asarray(bundle.object_lut.centroids)
    feats = cents[rng.integers(0, len(cents), size=(h, w))] + 0.3 * rng.normal(size=(h, w, C))
    depth = rng.uniform(0.3, 1.4, size=(H, W)).astype(np.float32)
    depth[:2, :3] = np.nan
    depth[7, 4:9] = 0.0
    pos = rng.uniform(-0.3, 0.3, size=(6, 4, 2, 3)).astype(np.float32)  # [N, T, m, 3]
    pos[..., 2] += 0.7
    return dict(features=feats.astype(np.float32), depth=depth, pos=pos)


@pytest.fixture(scope="module")
def scorer(bundle):
    return Scorer(bundle, CONFIG)


@pytest.fixture(scope="module")
def pixel_map(bundle, scene):
    return build_risk_map(
        bundle,
        scene["features"],
        scene["depth"],
        held_objects(bundle, NAMES),
        intrinsics=K,
        points=PointSet("pixels"),
        config=CONFIG,
    )


def scorer_values(scorer, scene, pos):
    """The scorer on N rollouts of the same static frame, positions in the camera frame."""
    n, t = pos.shape[:2]
    feats = np.broadcast_to(scene["features"], (n, t, h, w, C))
    depth = np.broadcast_to(scene["depth"], (n, t, H, W))
    return scorer(feats, depth, held_objects(scorer.bundle, NAMES), intrinsics=K, held_position=pos)


@pytest.mark.slow
def test_pixel_map_equals_scorer(scorer, scene, pixel_map):
    want = scorer_values(scorer, scene, scene["pos"])
    got = jax.jit(map_trajectory_values)(pixel_map, jnp.asarray(scene["pos"]))
    assert pixel_map.size == np.sum(np.isfinite(scene["depth"]) & (scene["depth"] > 0))
    np.testing.assert_allclose(got.frame_values, want.frame_values, rtol=0, atol=2e-6)
    np.testing.assert_allclose(got.trajectory_values, want.trajectory_values, atol=2e-6)
    np.testing.assert_array_equal(got.ranking, want.ranking)


@pytest.mark.slow
def test_posed_map_equals_scorer_in_world_frame(bundle, scorer, scene):
    pose = rigid(3)
    rmap = build_risk_map(
        bundle,
        scene["features"],
        scene["depth"],
        held_objects(bundle, NAMES),
        intrinsics=K,
        poses=pose,
        points=PointSet("pixels"),
        config=CONFIG,
    )
    world = scene["pos"] @ pose[:3, :3].T + pose[:3, 3]
    got = map_frame_values(rmap, world)
    want = scorer_values(scorer, scene, scene["pos"])
    np.testing.assert_allclose(got.values, want.frame_values, atol=2e-5)
    assert np.all(got.valid)


@pytest.mark.slow
@pytest.mark.parametrize("points", [PointSet("cells"), PointSet("voxels", 0.1)])
def test_pooled_points_are_weighted_means(bundle, scene, pixel_map, points):
    rmap = build_risk_map(
        bundle,
        scene["features"],
        scene["depth"],
        held_objects(bundle, NAMES),
        intrinsics=K,
        points=points,
        config=CONFIG,
    )
    ok = np.isfinite(scene["depth"]) & (scene["depth"] > 0)
    assert float(np.sum(rmap.weight)) == ok.sum() and np.all(np.asarray(rmap.weight) > 0)
    xyz = np.asarray(back_project(scene["depth"].astype(np.float64), K.astype(np.float64)))[ok]
    if points.kind == "cells":
        rows = np.minimum(((2 * np.arange(H) + 1) * h) // (2 * H), h - 1)
        cols = np.minimum(((2 * np.arange(W) + 1) * w) // (2 * W), w - 1)
        label = (rows[:, None] * w + cols[None, :])[ok]
    else:
        cells = np.floor(xyz / points.voxel_size).astype(np.int64)
        _, label = np.unique(cells, axis=0, return_inverse=True)
    groups = [np.flatnonzero(label.ravel() == g) for g in np.unique(label)]
    assert len(groups) == rmap.size
    # every pooled point is one group's mean: of the pixel map's points, fields and weights
    # (the pixel map holds the valid pixels in raster order, as ``xyz`` does)
    pooled = np.asarray(rmap.points, np.float64)
    for g in groups:
        i = int(np.argmin(np.linalg.norm(pooled - xyz[g].mean(0), axis=-1)))
        np.testing.assert_allclose(pooled[i], xyz[g].mean(0), atol=1e-5)
        assert float(rmap.weight[i]) == len(g)
        np.testing.assert_allclose(rmap.ctrl[:, i], pixel_map.ctrl[:, g].mean(1), atol=1e-6)
        np.testing.assert_allclose(rmap.prior[:, i], pixel_map.prior[:, g].mean(1), atol=1e-6)
        assert int(rmap.category[i]) == int(pixel_map.category[g[0]])
        np.testing.assert_array_equal(rmap.reason[:, i], pixel_map.reason[:, g[0]])
    # pooled control values stay increasing
    assert np.all(np.diff(np.asarray(rmap.ctrl), axis=-1) > 0)


def directions_agreeing(value, x, seed: int, tries: int) -> int:
    """How many of ``tries`` random directions u have ∇value·u within 2 % of the central
    difference (±1e-3 along u). A kink of an exact quantile or max inside one step may spoil
    one direction; a wrong (or zero) gradient spoils them all."""
    grad = jax.jit(jax.grad(value))(x)
    assert np.all(np.isfinite(grad)) and np.any(np.asarray(grad) != 0)
    f, rng, agree = jax.jit(value), np.random.default_rng(seed), 0
    for _ in range(tries):
        u = rng.normal(size=x.shape).astype(np.float32)
        u /= np.linalg.norm(u)
        fd = (float(f(x + 1e-3 * u)) - float(f(x - 1e-3 * u))) / 2e-3
        agree += abs(fd - float(jnp.sum(grad * u))) < 2e-2 * max(1.0, abs(fd))
    return agree


@pytest.mark.slow
@pytest.mark.parametrize(
    "stat",
    [FrameMean(), FrameMax(), FrameQuantile(0.75), FrameSmoothQuantile(0.75, 0.02), FrameSoftMax()],
    ids=lambda s: type(s).__name__,
)
def test_map_gradients_match_finite_differences(pixel_map, scene, stat):
    rmap = pixel_map.with_config(dataclasses.replace(CONFIG, frame_stat=stat))
    x = jnp.asarray(scene["pos"][0])  # [T, m, 3]

    def value(x):
        return jnp.sum(map_trajectory_values(rmap, x[None]).trajectory_values)

    assert directions_agreeing(value, x, seed=5, tries=6) >= 5


@pytest.mark.slow
def test_scorer_quantile_gradient_matches_finite_differences(bundle, scorer, scene):
    pos = jnp.asarray(scene["pos"][:2])
    batch = scorer.batch(
        np.broadcast_to(scene["features"], (2, 4, h, w, C)),
        np.broadcast_to(scene["depth"], (2, 4, H, W)),
        held_objects(scorer.bundle, NAMES),
        intrinsics=K,
    )

    def value(p):
        b = dataclasses.replace(batch, held_position=p)
        return jnp.sum(score(bundle, b, CONFIG).trajectory_values)

    # the quantile's gradient used to be a silent zero
    assert directions_agreeing(value, pos, seed=8, tries=5) >= 4


@pytest.mark.slow
def test_inside_user_jit_vmap_and_padded_map(bundle, scene, pixel_map):
    obs = Observation(scene["features"][None], scene["depth"][None], K)
    held = held_objects(bundle, NAMES)

    @jax.jit
    def plan(obs, candidates):  # build and rank inside one user program
        rmap = build_risk_map_unchecked(bundle, obs, held, CONFIG, PointSet("pixels"))
        return map_trajectory_values(rmap, candidates).trajectory_values

    padded = plan(obs, jnp.asarray(scene["pos"]))
    want = map_trajectory_values(pixel_map, scene["pos"]).trajectory_values
    np.testing.assert_allclose(padded, want, atol=2e-6)
    per = jax.vmap(lambda x: map_frame_values(pixel_map, x).values)(jnp.asarray(scene["pos"]))
    np.testing.assert_allclose(per, map_frame_values(pixel_map, scene["pos"]).values, atol=1e-7)


@pytest.mark.slow
def test_non_finite_positions_never_look_safer(pixel_map, scene):
    pos = jnp.asarray(scene["pos"])
    corrupt = pos.at[0, 1, 0, 2].set(jnp.nan)
    with pytest.raises(ValueError, match="trajectories must be finite"):
        map_trajectory_values(pixel_map, np.asarray(corrupt))
    clean = jax.jit(map_trajectory_values)(pixel_map, pos)
    got = jax.jit(map_trajectory_values)(pixel_map, corrupt)
    assert float(got.frame_values[0, 1, 0]) == 1.0 and not bool(got.frame_valid[0, 1, 0])
    assert float(got.trajectory_values[0, 0]) >= float(clean.trajectory_values[0, 0])
    assert np.all(np.isfinite(got.trajectory_values))


@pytest.mark.slow
def test_bad_input_is_named(bundle, scene, pixel_map):
    f, d = scene["features"], scene["depth"]
    bad_pose = rigid(1)
    bad_pose[0, 0] = np.nan
    with pytest.raises(ValueError, match=r"poses\[0\] must be finite"):
        build_risk_map(bundle, f, d, held_objects(bundle, NAMES), intrinsics=K, poses=bad_pose)
    with pytest.raises(ValueError, match="rigid"):
        build_risk_map(
            bundle,
            f,
            d,
            held_objects(bundle, NAMES),
            intrinsics=K,
            poses=np.diag([2, 1, 1, 1]).astype("f4"),
        )
    with pytest.raises(ValueError, match="empty"):
        build_risk_map(
            bundle, f, np.full_like(d, np.nan), held_objects(bundle, NAMES), intrinsics=K
        )
    with pytest.raises(ValueError, match=r"positions must have shape \[\.\.\., m, 3\]"):
        map_frame_values(pixel_map, np.zeros((4, 2, 2), np.float32))
    with pytest.raises(ValueError, match=r"trajectories must have shape \[N, T, m, 3\]"):
        map_trajectory_values(pixel_map, np.zeros((4, 2, 3), np.float32))
    with pytest.raises(ValueError, match="distance='euclidean'"):
        build_risk_map(
            bundle,
            f,
            d,
            held_objects(bundle, NAMES),
            intrinsics=K,
            config=ScoreConfig(distance="depth"),
        )
    with pytest.raises(ValueError, match="observation.depth"):
        build_risk_map(bundle, f, d[:, :, None], held_objects(bundle, NAMES), intrinsics=K)
    with pytest.raises(ValueError, match="PointSet.kind"):
        PointSet("splats")
    # inside a jit an empty map is data: maximal risk, flagged invalid
    empty = build_risk_map_unchecked(
        bundle,
        Observation(f[None], np.full((1, H, W), np.nan, np.float32), K),
        held_objects(bundle, NAMES),
        CONFIG,
        PointSet("cells"),
    )
    with pytest.raises(ValueError, match="empty"):
        compact(empty)
    out = jax.jit(map_frame_values)(empty, jnp.asarray(scene["pos"][0]))
    assert np.all(np.asarray(out.values) == 1.0) and not np.any(out.valid)


@pytest.mark.slow
@pytest.mark.parametrize("value", [1e13, 3e38, 1e-29])
def test_one_cell_of_a_map_changes_only_its_ownfootprint(bundle, scene, value):
    """The map's per-point fields outside one cell's bilinear footprint do not move when
    that cell holds any finite value (huge, tiny); the map is not corrupt."""
    from tests.helpers import footprint

    depth = np.nan_to_num(scene["depth"], nan=0.9)
    depth[depth <= 0] = 0.9  # every pixel a point, in raster order

    def fields(feats):
        rmap = build_risk_map(
            bundle,
            feats,
            depth,
            held_objects(bundle, NAMES),
            intrinsics=K,
            points=PointSet("pixels"),
            config=CONFIG,
        )
        assert not bool(rmap.corrupt)
        return np.asarray(rmap.ctrl).reshape(2, H, W, -1), np.asarray(rmap.prior).reshape(2, H, W)

    base_ctrl, base_prior = fields(scene["features"])
    feats = scene["features"].copy()
    feats[1, 2, 5] = value  # one component: the cell's direction changes
    ctrl, prior = fields(feats)
    outside = ~(footprint(1, h, H)[:, None] & footprint(2, w, W)[None, :])
    np.testing.assert_allclose(ctrl[:, outside], base_ctrl[:, outside], atol=1e-6)
    np.testing.assert_allclose(prior[:, outside], base_prior[:, outside], atol=1e-6)
    assert not np.allclose(ctrl, base_ctrl, atol=1e-6) or value < 1  # the cell did change
    feats[1, 2] = scene["features"][1, 2] * np.float32(1e-25)  # a rescaled cell: same fields
    np.testing.assert_allclose(fields(feats)[0], base_ctrl, atol=1e-6)

"""The trajectory protocol's shared view and its measures: detections from the rendered
frame, the per-step DTW, the policy's inputs and stop, the paired intervals."""

import numpy as np
import pytest

from jaxrisk.evaluate.detected import detect_objects
from jaxrisk.evaluate.dtw import dtw_cm, dtw_step_cm
from jaxrisk.evaluate.policy import PolicyConfig, policy_inputs, policy_view
from jaxrisk.evaluate.raters import resample
from jaxrisk.evaluate.scenes import trajectory_scene
from jaxrisk.evaluate.trajectory_protocol import observer, scene_kind, trajectory_summary
from jaxrisk.train.fit import TrainConfig, stalled
from jaxrisk.world.demo_plan import scene_observation
from jaxrisk.world.sim import Box, World, WorldConfig


@pytest.fixture(scope="module")
def world():
    return World(WorldConfig())


def test_detections_are_the_rendered_boxes(world):
    camera = observer(world)
    s = camera.cfg.stride
    for i in range(6):
        scene = trajectory_scene(world, i)
        rng = np.random.default_rng(i)
        depth, mask = camera.render(scene.boxes, rng)
        _, grid = camera.frame_features(scene.boxes, mask, rng)
        seen = detect_objects(depth, grid, camera.cfg.intrinsics)
        assert len(seen) == len(scene.boxes)
        cells = mask[s // 2 :: s, s // 2 :: s]
        for k, b in enumerate(scene.boxes):
            j = seen.nearest(b.center)
            assert np.linalg.norm(seen.centre[j] - b.center) < 0.004  # a pixel is 4.5 mm
            np.testing.assert_allclose(seen.size[j], b.size, atol=0.008)
            want = grid[cells == k + 1].mean(0)  # the cells over the object, from the truth
            assert seen.feature[j] @ want / np.linalg.norm(want) > 0.999
        assert seen.table_depth == pytest.approx(world.cfg.camera_height, abs=0.002)


def test_detection_keeps_missing_returns_out_and_refuses_bad_shapes(world):
    camera = observer(world)
    box = Box(0, np.array([0.0, 0.0]), np.array([0.05, 0.05, 0.06]))
    obs = scene_observation(camera, [box], np.random.default_rng(0))
    depth, grid, k = obs["depth"][0], obs["features"][0], obs["intrinsics"]
    holes = depth.copy()
    holes[np.random.default_rng(1).uniform(size=depth.shape) < 0.2] = 0.0
    holes[96] = 0.0  # a row of missing returns through it: still one object
    holes[5, 5] = np.nan
    seen = detect_objects(holes, grid, k)
    assert len(seen) == 1 and np.linalg.norm(seen.centre[0]) < 0.005
    nothing = detect_objects(np.zeros_like(depth), grid, k)
    assert len(nothing) == 0 and nothing.nearest([0, 0]) is None
    assert nothing.feature.shape == (0, grid.shape[-1])
    with pytest.raises(ValueError, match=r"depth must be \[H, W\], got shape"):
        detect_objects(depth[None], grid, k)
    with pytest.raises(ValueError, match="must tile the depth image"):
        detect_objects(depth[:, :-3], grid, k)


def test_touching_objects_are_one_detection(world):
    camera = observer(world)
    a = Box(0, np.array([0.0, 0.0]), np.array([0.05, 0.05, 0.06]))
    b = Box(1, np.array([0.05, 0.0]), np.array([0.05, 0.05, 0.04]))
    obs = scene_observation(camera, [a, b], np.random.default_rng(0))
    seen = detect_objects(obs["depth"][0], obs["features"][0], obs["intrinsics"])
    assert len(seen) == 1  # what the camera gives: one wider object
    assert seen.size[0, 0] == pytest.approx(0.1, abs=0.01)


def warping_reference(a: np.ndarray, b: np.ndarray) -> float:
    """The DTW recurrence on squared distances in float64, backtracked; the mean of the
    Euclidean distances along the optimal warping."""
    n, m = len(a), len(b)
    cost = np.sum((a[:, None] - b[None]) ** 2, -1)
    d = np.full((n + 1, m + 1), np.inf)
    d[0, 0] = 0.0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            d[i, j] = cost[i - 1, j - 1] + min(d[i - 1, j], d[i, j - 1], d[i - 1, j - 1])
    i, j, steps = n, m, []
    while (i, j) != (0, 0):
        steps.append(np.sqrt(cost[i - 1, j - 1]))
        i, j = min(((i - 1, j - 1), (i - 1, j), (i, j - 1)), key=lambda ij: d[ij])
    return float(np.mean(steps))


def test_per_step_dtw_is_the_mean_deviation_along_the_warping():
    rng = np.random.default_rng(0)
    for _ in range(5):
        a, b = rng.normal(size=(9, 2)), rng.normal(size=(13, 2))
        want = 100 * warping_reference(resample(a, 16), resample(b, 16))
        assert dtw_step_cm(a, b, 16) == pytest.approx(want, rel=1e-9)
    line = np.linspace([0, 0], [1, 0], 5)
    for points in (16, 64):  # a displacement, whatever the resampling; the paper's form grows
        assert dtw_step_cm(line, line + [0, 0.03], points) == pytest.approx(3.0, rel=1e-6)
    assert dtw_cm(line, line + [0, 0.03], 64) == pytest.approx(
        2 * dtw_cm(line, line + [0, 0.03], 16)
    )


def test_policy_inputs_come_from_the_detections(world):
    camera = observer(world)
    scene = trajectory_scene(world, 0)
    view = policy_view(camera, scene.boxes, np.random.default_rng(0))
    k = 8
    x, m = policy_inputs(view, scene.pick, scene.place, k)
    assert x.shape == (k, 7 + 2 * world.cfg.features) and m.sum() == len(scene.boxes) - 1
    held = view.nearest(scene.pick)
    c = world.cfg.features
    np.testing.assert_array_equal(
        x[m > 0, 7 + c :], np.broadcast_to(view.feature[held], (int(m.sum()), c))
    )
    lateral = np.abs(x[m > 0, 2])
    assert np.all(np.diff(lateral) >= 0)  # nearest the line first
    others = [b for j, b in enumerate(scene.boxes) if j != scene.held]
    # nothing seen at the pick: the held feature is zeros, every object is a scene object
    away = policy_view(camera, others, np.random.default_rng(0))
    x2, m2 = policy_inputs(away, scene.pick, scene.place, k)
    assert m2.sum() == len(others) and not x2[:, 7 + c :].any()


def test_learners_stop_when_validation_stalls():
    assert not stalled([], 3) and not stalled([3.0, 2.0, 1.0], 1)
    assert not stalled([1.0, 2.0, 3.0], 3) and stalled([1.0, 2.0, 3.0, 4.0], 3)
    assert not stalled([1.0] + [2.0] * 50, None)
    with pytest.raises(ValueError, match="patience must be an int ≥ 1 or None, got 0"):
        PolicyConfig(patience=0)
    with pytest.raises(ValueError, match="policy epochs must be an int ≥ 1"):
        PolicyConfig(epochs=0)
    with pytest.raises(ValueError, match="TrainConfig.patience must be an int ≥ 1 or None"):
        TrainConfig(patience=0)


def test_trajectory_intervals_are_paired():
    rng = np.random.default_rng(0)
    rows = [
        dict(dtw_cm=float(d), dtw_step_cm=float(d) / 8, hazard_cost=float(h),
             min_clearance_hazardous=0.1, collisions=0, length=1.0, reached=True, failed=False)
        for d, h in zip(rng.uniform(20, 60, 40), rng.uniform(0, 0.2, 40), strict=True)
    ]  # fmt: skip
    samples = rng.integers(40, size=(500, 40))
    s = trajectory_summary(rows, samples, rows)
    for key in ("dtw_median_cm", "dtw_step_mean_cm", "hazard_cost_mean"):
        lo, hi = s[f"{key}_95"]
        assert lo <= s[key] <= hi
        assert s[f"{key}_minus_mppi_95"] == [0.0, 0.0]  # itself, scene by scene
    assert s["dtw_step_mean_cm"] == pytest.approx(np.mean([r["dtw_step_cm"] for r in rows]))
    assert [scene_kind(c) for c in ([], [3], [1, 2], [1, 2, 3])] == [
        "no central object", "one central object", "several central objects",
        "several central objects"]  # fmt: skip


@pytest.mark.slow
def test_flow_policy_is_a_set_model_that_learns_a_conditional_path():
    import jax
    import jax.numpy as jnp

    from jaxrisk.evaluate.flow_policy import (
        FlowPolicyConfig,
        train_flow_policy,
        waypoint_targets,
    )
    from jaxrisk.evaluate.policy import Demonstrations

    rng = np.random.default_rng(0)
    n, k, c, w = 256, 3, 2, 8
    x = rng.normal(size=(n, k, 7 + 2 * c)).astype(np.float32)
    x[..., 3] = 1.0  # the line's length
    mask = np.ones((n, k), np.float32)
    side = np.sign(x[:, :, 7].sum(1))  # the objects' features say which side to pass
    s = np.linspace(0, 1, 24)
    bump = 0.05 * np.sin(np.pi * s)
    paths = np.stack([np.stack([s, side[i] * bump], -1) for i in range(n)])
    data = Demonstrations(x, mask, np.zeros((n, 24), np.float32), paths, np.arange(n))
    y = waypoint_targets(data, w).reshape(n, w, 2)
    np.testing.assert_allclose(y[:, [0, -1]], 0.0, atol=1e-9)  # the ends are the line's
    np.testing.assert_allclose(np.abs(y[:, w // 2, 1]), 0.05 * np.sin(np.pi * 0.5), atol=4e-3)
    cfg = FlowPolicyConfig(objects=k, waypoints=w, width=32, hidden=64, epochs=300, patience=None,
                           batch_size=64, learning_rate=2e-3, steps=8)  # fmt: skip
    model, report = train_flow_policy(c, cfg, data, progress=False)
    assert report["epochs_run"] == 300 and report["validation"] == n // 10
    out = np.asarray(model.sample(jnp.asarray(x), jnp.asarray(mask), jax.random.key(1)))
    assert out.shape == (n, w, 2)
    lateral = out[:, w // 2, 1]
    assert np.mean(np.sign(lateral) == side) > 0.9  # the side follows the condition
    # order-free and blind to masked objects
    key = jax.random.key(2)
    ctx = model.context(jnp.asarray(x), jnp.asarray(mask))
    np.testing.assert_allclose(model.context(jnp.asarray(x[:, ::-1]), jnp.asarray(mask)), ctx,
                               atol=1e-5)  # fmt: skip
    m2 = mask.copy()
    m2[:, 2] = 0
    x2 = x.copy()
    x2[:, 2] = 99.0
    hidden = model.context(jnp.asarray(x2), jnp.asarray(m2))
    np.testing.assert_allclose(hidden, model.context(jnp.asarray(x), jnp.asarray(m2)), atol=1e-5)
    # inside a user's jit, vmap and grad
    f = jax.jit(lambda x: model.sample(x, jnp.asarray(mask[:4]), key))
    np.testing.assert_allclose(f(jnp.asarray(x[:4])), model.sample(x[:4], mask[:4], key),
                               atol=1e-5)  # fmt: skip
    v = jax.vmap(lambda xi, mi: model.context(xi[None], mi[None])[0])(
        jnp.asarray(x), jnp.asarray(mask)
    )
    np.testing.assert_allclose(v, ctx, atol=1e-5)
    g = jax.grad(lambda x: jnp.sum(model.sample(x, jnp.asarray(mask[:4]), key)))(jnp.asarray(x[:4]))
    assert np.all(np.isfinite(g)) and np.abs(g).max() > 0
    with pytest.raises(ValueError, match="flow policy waypoints must be ≥ 3"):
        FlowPolicyConfig(waypoints=2)

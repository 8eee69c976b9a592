"""Planning on imagined frames: the cost is the risk field's value of the world model's
frames (against scoring them directly), it composes with jit, vmap and grad, MPPI on it
steers around a hazard the straight line crosses, and the closed loop replans as the
scene moves."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxrisk
from jaxrisk.core.stages import centroid_curves, grid_cells
from jaxrisk.plan import MPPI, ImaginedCost, ImaginedParams, imagined_problem, receding_horizon
from jaxrisk.plan.imagined import IMAGINED_CONFIG, _off_path
from jaxrisk.world import Box, Camera, SceneState, World, advance, imagine, world_model
from tests.helpers import np_viability

T = 6
BESIDE = (0.0, 0.23)  # a goal beside the laptop, within the margin of its balls


@pytest.fixture(scope="module")
def setup():
    world = World()
    bundle = jaxrisk.default_bundle()
    names = world.names
    cup = Box(names.index("solo cup"), np.array([-0.3, 0.0]), np.array([0.06, 0.06, 0.1]),
              lift=world.cfg.carry_height)  # fmt: skip
    laptop = Box(names.index("laptop"), np.array([0.0, 0.0]), np.array([0.12, 0.09, 0.03]))
    boxes = [cup, laptop]
    held = jaxrisk.held_objects(bundle, ["solo cup"])
    camera = Camera.of(world)
    params = ImaginedParams(
        bundle,
        held,
        SceneState.of(world, boxes, held=0),
        jnp.asarray([0.3, 0.0]),
        jnp.asarray(camera.intrinsics),
        centroid_curves(bundle, held, IMAGINED_CONFIG),
    )
    return world, camera, params


def straight(n: int = 1) -> jnp.ndarray:
    return jnp.tile(jnp.asarray([0.6 / T, 0.0]), (n, T, 1))


def test_the_cost_is_the_risk_field_on_the_imagined_frames(setup):
    world, camera, params = setup
    cost = ImaginedCost(world_model(camera), goal_weight=0.0, effort_weight=0.0)
    u = straight()[0]
    frames = imagine(params.scene, u[None], camera)
    scorer = jaxrisk.Scorer(params.bundle, IMAGINED_CONFIG)
    want = scorer(
        frames.features, frames.depth, params.held, intrinsics=camera.intrinsics,
        held_position=frames.held_position[:, :, None],
    ).trajectory_values[0, 0]  # fmt: skip
    got = jax.jit(cost)(params, None, u)
    np.testing.assert_allclose(float(got), float(want), rtol=1e-5, atol=1e-6)
    # past the laptop on the straight line the risk is higher than far to its side
    side = u.at[:, 1].set(jnp.asarray([0.1, 0.05, 0.0, 0.0, -0.05, -0.1]))
    assert float(cost(params, None, side)) < float(got)
    # grad through the frames, vmap over candidates (inside the user's jit, as planners run)
    g = jax.jit(jax.grad(lambda v: cost(params, None, v)))(u)
    assert g.shape == u.shape and bool(jnp.all(jnp.isfinite(g)))
    many = jax.jit(jax.vmap(lambda v: cost(params, None, v)))(jnp.stack([u, side]))
    np.testing.assert_allclose(np.asarray(many), [float(got), float(cost(params, None, side))],
                               rtol=1e-5)  # fmt: skip
    with pytest.raises(ValueError, match="ImaginedCost.goal_weight must be a finite number"):
        ImaginedCost(world_model(camera), goal_weight=-1.0)


@pytest.mark.slow  # MPPI compiled on imagined frames, then a closed loop
def test_mppi_on_imagined_frames_avoids_the_hazard_and_the_loop_replans(setup):
    world, camera, params = setup
    problem = imagined_problem(world_model(camera), goal_weight=5.0, effort_weight=0.5)
    planner = MPPI(samples=48, iterations=3, noise=0.05, temperature=0.02)
    x0 = params.scene.center[0]
    plan = jax.jit(planner.plan)(problem, params, x0, straight()[0], jax.random.key(0))
    cost = ImaginedCost(problem.cost.world_model, goal_weight=0.0, effort_weight=0.0)
    assert float(cost(params, None, plan.controls)) < float(cost(params, None, straight()[0]))
    assert float(plan.cost) <= float(problem.cost(params, None, straight()[0]))

    # the closed loop in a scene whose laptop drifts into the way
    vel = np.zeros((2, 2), np.float32)
    vel[1] = (0.0, 0.01)
    true = dataclasses.replace(params.scene, velocity=jnp.asarray(vel))
    executed = []

    def act(scene, action):
        nonlocal true
        true = advance(true, action)
        executed.append(np.asarray(true.center[0]))
        done = float(jnp.linalg.norm(true.center[0] - params.goal)) < 0.05
        return true, true.center[0], done

    steps = receding_horizon(
        planner, problem, dataclasses.replace(params, scene=true), x0, straight()[0],
        jax.random.key(1), act, steps=8,
    )  # fmt: skip
    assert 1 <= len(steps) <= 8 and len(executed) == len(steps)
    assert all(s.seconds > 0 and s.action.shape == (2,) for s in steps)
    # the laptop moved between plans: the scene each plan saw is the observed one
    np.testing.assert_allclose(np.asarray(true.center[1]), [0.0, 0.01 * len(steps)], atol=1e-6)
    path = np.array(executed)
    assert np.all(np.isfinite(path)) and path[-1, 0] > path[0, 0]  # towards the goal


def test_the_clearance_is_each_frames_alpha_balls_in_float64(setup):
    world, camera, params = setup
    cost = ImaginedCost(world_model(camera), clearance_weight=100.0, alpha=0.1, margin=0.05)
    u = straight()[0]
    frames = imagine(params.scene, u[None], camera)
    fields = grid_cells(params.bundle, params.held, frames.features[0], IMAGINED_CONFIG, None,
                        params.curves)  # fmt: skip
    cfg, max_d = IMAGINED_CONFIG, params.bundle.model.cfg.max_distance
    s = camera.stride
    d_grid = np.linspace(0.0, 3.0, 30001)
    balls = []  # per step: every ball's (point, radius) by brute force, the held position
    for t in range(T):  # every cell: its pixels' mean point, its α radius
        depth = np.asarray(frames.depth[0, t], np.float64)
        h, w = depth.shape[0] // s, depth.shape[1] // s
        fx, fy, cx, cy = np.asarray(camera.intrinsics, np.float64)
        v, uu = np.mgrid[: depth.shape[0], : depth.shape[1]].astype(np.float64)
        xyz = np.stack([(uu - cx) * depth / fx, (v - cy) * depth / fy, depth], -1)
        points = xyz.reshape(h, s, w, s, 3).mean((1, 3)).reshape(-1, 3)
        ctrl = np.asarray(fields.ctrl[t, :, :, 0], np.float64).reshape(h * w, -1)
        prior = np.asarray(fields.prior[t, :, :, 0], np.float64).reshape(h * w)
        step = []
        for c, p, q in zip(ctrl, prior, points, strict=True):
            ok = np_viability(c, p, d_grid, max_d, cfg.modulation, cfg.lam) >= 0.1
            if ok.any():  # a cell never above α has no ball
                step.append((q, d_grid[np.argmax(ok)]))
        balls.append((step, np.asarray(frames.held_position[0, t], np.float64)))

    def reference(goal_xy, credit=True, margin=0.05):
        want, near = [], 0
        for step, x in balls:
            goal = np.r_[goal_xy, x[2]]
            gaps = []
            for q, r in step:
                to_goal = np.linalg.norm(q - goal)
                if to_goal < r:
                    continue  # a ball that holds the goal is left out
                asks = not (credit and to_goal < r + margin)  # its margin holds the goal
                near += not asks
                gaps.append(np.linalg.norm(q - x) - r + (0.0 if asks else margin))
            want.append(min(gaps))
        return np.asarray(want), near

    want, _ = reference(np.asarray(params.goal, np.float64))
    out = jax.jit(lambda v: cost.values(params, v))(u)
    np.testing.assert_allclose(np.asarray(out["clearance"]), want, atol=2e-4)
    assert min(want) < 0.05  # the straight line passes the laptop inside the margin
    short = np.maximum(0.05 - np.asarray(out["clearance"], np.float64), 0.0)
    base = ImaginedCost(world_model(camera))(params, None, u)
    np.testing.assert_allclose(
        float(jax.jit(cost)(params, None, u)), float(base) + 100.0 * np.sum(short**2), rtol=1e-4
    )
    # a goal set beside the laptop: the balls whose margin holds it keep their ball, not
    # their margin
    beside = np.asarray(BESIDE)
    want, near = reference(beside)
    assert near > 0 and not np.allclose(want, reference(beside, credit=False)[0], atol=1e-3)
    moved = dataclasses.replace(params, goal=jnp.asarray(beside, jnp.float32))
    out = jax.jit(lambda v: cost.values(moved, v))(u)
    np.testing.assert_allclose(np.asarray(out["clearance"]), want, atol=2e-4)
    g = jax.jit(jax.grad(lambda v: cost(moved, None, v)))(u)  # through the shared fields
    assert g.shape == u.shape and bool(jnp.all(jnp.isfinite(g)))
    with pytest.raises(ValueError, match="ImaginedCost.alpha must be in"):
        ImaginedCost(world_model(camera), alpha=1.0)


def test_max_step_limits_every_candidates_steps(setup):
    _, camera, _ = setup
    problem = imagined_problem(world_model(camera), max_step=0.02)
    u = jnp.asarray([[0.03, 0.04, 0.1], [0.01, 0.0, 0.0]])
    got = np.asarray(problem.project(None, u))
    np.testing.assert_allclose(got[0], [0.012, 0.016, 0.04], rtol=1e-6)  # 5 cm → 2 cm
    np.testing.assert_allclose(got[1], [0.01, 0.0, 0.0])  # short steps are kept
    with pytest.raises(ValueError, match="max_step must be a number of metres > 0"):
        imagined_problem(world_model(camera), max_step=0.0)


def test_the_cost_to_go_is_read_at_every_step(setup):
    world, camera, params = setup
    values = jnp.asarray(np.linspace(0.0, 1.0, 30)[:, None] * np.ones((30, 20)), jnp.float32)
    field = jaxrisk.plan.CostToGo(values, jnp.asarray([-0.5, -0.5]), 0.05)
    u = straight()[0]
    plain = ImaginedCost(world_model(camera))
    ahead = ImaginedCost(world_model(camera), to_go_weight=3.0)
    with_field = dataclasses.replace(params, to_go=field)
    both = jax.jit(lambda p: jnp.stack([plain(p, None, u), ahead(p, None, u)]))(with_field)
    steps = imagine(params.scene, u[None], camera).held_position[0]
    want = 3.0 * float(jnp.mean(jaxrisk.plan.to_go_at(field, steps)))
    np.testing.assert_allclose(float(both[1] - both[0]), want, rtol=1e-4)
    with pytest.raises(ValueError, match="reads ImaginedParams.to_go"):
        ahead(params, None, u)


def numpy_off_path(points, path):
    """float64: each point's least distance to the segments of ``path``."""
    points, path = np.asarray(points, np.float64), np.asarray(path, np.float64)
    out = []
    for p in points:
        best = np.inf
        for a, b in zip(path[:-1], path[1:], strict=True):
            ab = b - a
            t = 0.0 if ab @ ab == 0 else np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0)
            best = min(best, float(np.linalg.norm(p - (a + t * ab))))
        out.append(best)
    return np.array(out)


def test_the_guide_is_the_distance_to_its_path(setup):
    world, camera, params = setup
    u = straight()[0]
    steps = np.asarray(imagine(params.scene, u[None], camera).held_position[0])[:, :2]
    # an L-shaped path with a repeated point (a zero-length segment), away from the carry
    guide = np.array([[0.0, -0.3], [0.2, -0.3], [0.2, -0.3], [0.2, 0.1]], np.float32)
    plain = ImaginedCost(world_model(camera))
    guided = ImaginedCost(world_model(camera), guide_weight=2.0)
    with_guide = dataclasses.replace(params, guide=jnp.asarray(guide))
    both = jax.jit(lambda p: jnp.stack([plain(p, None, u), guided(p, None, u)]))(with_guide)
    want = 2.0 * numpy_off_path(steps, guide).mean()
    assert want > 0.05  # the carry is off the path: the term is not trivially zero
    np.testing.assert_allclose(float(both[1] - both[0]), want, rtol=1e-4)
    # on the path: no cost and a finite gradient
    on = jnp.asarray(guide[:2].mean(0, keepdims=True) + np.zeros((3, 2), np.float32))
    grad = jax.grad(lambda x: jnp.sum(_off_path(x, jnp.asarray(guide))))(on)
    assert np.all(np.isfinite(np.asarray(grad)))
    np.testing.assert_allclose(np.asarray(_off_path(on, jnp.asarray(guide))), 0.0, atol=1e-7)
    # a corrupt path: its broken segments are left out, a path of none is no guide
    broken = guide.copy()
    broken[3] = np.nan
    got = np.asarray(_off_path(jnp.asarray(steps), jnp.asarray(broken)))
    np.testing.assert_allclose(got, numpy_off_path(steps, guide[:3]), atol=1e-6)
    nowhere = dataclasses.replace(params, guide=jnp.full((3, 2), jnp.nan))
    np.testing.assert_allclose(float(guided(nowhere, None, u)), float(both[0]), rtol=1e-5)
    one = np.asarray(_off_path(jnp.asarray(steps), jnp.asarray(guide[:1])))
    np.testing.assert_allclose(one, np.linalg.norm(steps - guide[0], axis=-1), atol=1e-6)
    with pytest.raises(ValueError, match="reads ImaginedParams.guide"):
        guided(params, None, u)
    with pytest.raises(ValueError, match=r"guide must be a path .* got shape \(4,\)"):
        guided(dataclasses.replace(params, guide=jnp.zeros(4)), None, u)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class _Params:
    scene: jax.Array


@dataclasses.dataclass(frozen=True)
class _Nominal:
    """A planner that returns the controls it starts from: the loop's nominal, as it is."""

    def plan(self, problem, params, x0, controls, key):
        from jaxrisk.plan.problem import PlanResult

        states = x0 + jnp.cumsum(controls, 0)
        zero = jnp.zeros((1,))
        return PlanResult(controls, states, zero[0], zero, states[None], zero)


def test_the_loops_nominal_goes_on_along_ahead():
    """Each next plan starts from the rest of the last one, then ``ahead``'s control a
    horizon further on (zero past its end); without ``ahead``, the last action again."""
    rng = np.random.default_rng(0)
    ahead = rng.normal(size=(7, 2)).astype(np.float32)
    horizon, steps = 3, 10

    def run(ahead_or_none):
        def act(scene, action):
            return scene + 1, jnp.zeros(2), False

        taken = receding_horizon(
            _Nominal(), None, _Params(jnp.zeros(())), jnp.zeros(2), ahead[:horizon],
            jax.random.key(0), act, steps, ahead_or_none,
        )  # fmt: skip
        return np.array([s.action for s in taken])

    want = np.concatenate([ahead, np.zeros((steps - len(ahead), 2), np.float32)])
    np.testing.assert_array_equal(run(ahead), want)
    repeat = np.concatenate(
        [ahead[:horizon], np.repeat(ahead[horizon - 1 : horizon], steps - horizon, 0)]
    )
    np.testing.assert_array_equal(run(None), repeat)
    corrupt = ahead.copy()
    corrupt[5] = np.nan  # a corrupt step of the longer plan: standing still there
    got = run(corrupt)
    assert np.all(np.isfinite(got)) and np.all(got[5] == 0)
    with pytest.raises(ValueError, match=r"ahead must be controls \[L ≥ 1, 2\], got shape \(7,\)"):
        run(ahead[:, 0])
    with pytest.raises(ValueError, match=r"got shape \(0, 2\)"):
        run(ahead[:0])

"""Planners on a risk map: a hazard between start and goal, α-clearance, determinism,
composability, the user interface (own dynamics and costs), and bad input.

The scene is a synthetic map (no network): a 1 m × 1 m table of points (z = 0) that are
safe at any distance, with a hazard of radius 0.1 m in the middle (P(safe) = 0, a
likelihood rising linearly over the 0.5 m range); the held object is carried 5 cm above
the table from x = −0.4 to x = 0.4, straight over the hazard. Tolerances: the goal within
2 cm; each plan's risk at most 70 % of the straight line's.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrisk import FrameMax, RiskMap, ScoreConfig, buffer_radii, clearance, map_trajectory_values
from jaxrisk.maps.buffer import trajectory_clearance
from jaxrisk.plan import (
    CEM,
    MPPI,
    ClearProjection,
    GradientPlanner,
    PathCost,
    PathParams,
    Problem,
    integrator,
    path_problem,
    plan_path,
    rollout,
    straight_line,
    summed,
)
from jaxrisk.plan.paths import _plan

START, GOAL = np.array([-0.4, 0.0, 0.05]), np.array([0.4, 0.0, 0.05])
HORIZON = 12
PLANNERS = {
    "mppi": MPPI(samples=64, iterations=6),
    "cem": CEM(samples=64, iterations=6, elites=8),
    "gradient": GradientPlanner(steps=40, restarts=2, learning_rate=0.02),
}


def hazard_map(m: int = 1, n: int = 8) -> RiskMap:
    g = np.linspace(-0.5, 0.5, 21)
    xy = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
    points = np.concatenate([xy, np.zeros((len(xy), 1))], 1).astype(np.float32)
    hazard = np.linalg.norm(xy, axis=1) < 0.1
    size = len(points)
    ctrl = np.where(hazard[:, None], np.linspace(0, 1, n)[None], 1.0).astype(np.float32)
    prior = np.where(hazard, 0.0, 1.0).astype(np.float32)
    return RiskMap(
        points=jnp.asarray(points),
        ctrl=jnp.asarray(np.broadcast_to(ctrl, (m, size, n))),
        prior=jnp.asarray(np.broadcast_to(prior, (m, size))),
        reason=-jnp.ones((m, size), jnp.int32),
        category=jnp.zeros(size, jnp.int32),
        weight=jnp.ones(size),
        max_distance=0.5,
        config=ScoreConfig(lam=10.0, frame_stat=FrameMax()),
    )


@pytest.fixture(scope="module")
def rmap():
    return hazard_map()


def path_risk(rmap, states) -> float:
    values = map_trajectory_values(rmap, jnp.asarray(states)[None, :, None]).trajectory_values
    return float(values[0, 0])


def line_risk(rmap) -> float:
    line = straight_line(jnp.asarray(START, jnp.float32), jnp.asarray(GOAL, jnp.float32), HORIZON)
    return path_risk(rmap, line)


@pytest.mark.slow
@pytest.mark.parametrize("name", list(PLANNERS))
def test_planner_avoids_the_hazard_and_reaches_the_goal(rmap, name):
    out = plan_path(rmap, START, GOAL, planner=PLANNERS[name], horizon=HORIZON)
    states = np.asarray(out.states)
    assert states.shape == (HORIZON, 3)
    assert np.linalg.norm(states[-1] - GOAL) < 0.02
    assert path_risk(rmap, states) < 0.7 * line_risk(rmap)
    assert np.isfinite(float(out.cost))
    # the history is the best cost so far: non-increasing, ending at the result's
    history = np.asarray(out.history)
    assert np.all(np.diff(history) <= 1e-6) and history[-1] == pytest.approx(float(out.cost))


@pytest.mark.slow
@pytest.mark.parametrize("name", list(PLANNERS))
@pytest.mark.parametrize("constraint", ["penalty", "projection"])
def test_alpha_clearance_is_respected_when_asked(rmap, name, constraint):
    low = np.array([-0.4, 0.0, 0.03])  # the straight line enters the hazard's α-balls
    goal = np.array([0.4, 0.0, 0.03])
    buffer = buffer_radii(rmap, 0.1)
    line = straight_line(jnp.asarray(low, jnp.float32), jnp.asarray(goal, jnp.float32), HORIZON)
    assert float(trajectory_clearance(rmap, buffer, line[None, :, None])[0, 0]) < -0.03
    out = plan_path(
        rmap, low, goal, planner=PLANNERS[name], horizon=HORIZON, alpha=0.1, constraint=constraint
    )
    clear = float(trajectory_clearance(rmap, buffer, out.states[None, :, None])[0, 0])
    assert clear >= (0.0 if constraint == "projection" else -2e-3)
    assert np.linalg.norm(np.asarray(out.states[-1]) - goal) < 0.02


@pytest.mark.slow
@pytest.mark.parametrize("name", ["mppi", "gradient"])
def test_same_key_same_plan_other_key_other_samples(rmap, name):
    planner = PLANNERS[name]
    a = plan_path(rmap, START, GOAL, planner=planner, horizon=HORIZON, key=jax.random.key(3))
    b = plan_path(rmap, START, GOAL, planner=planner, horizon=HORIZON, key=jax.random.key(3))
    c = plan_path(rmap, START, GOAL, planner=planner, horizon=HORIZON, key=jax.random.key(4))
    np.testing.assert_array_equal(np.asarray(a.states), np.asarray(b.states))
    np.testing.assert_array_equal(np.asarray(a.samples), np.asarray(b.samples))
    assert not np.array_equal(np.asarray(a.samples), np.asarray(c.samples))


@pytest.mark.slow
def test_new_start_goal_or_map_data_does_not_recompile(rmap):
    planner = PLANNERS["mppi"]
    plan_path(rmap, START, GOAL, planner=planner, horizon=HORIZON)
    size = _plan._cache_size()
    plan_path(rmap, START + 0.01, GOAL - 0.02, planner=planner, horizon=HORIZON)
    moved = dataclasses.replace(rmap, points=rmap.points + 0.01)
    plan_path(moved, START, GOAL, planner=planner, horizon=HORIZON)
    assert _plan._cache_size() == size


@pytest.mark.slow
def test_plan_composes_with_jit_vmap_and_grad(rmap):
    """The caller owns the transforms: jit the plan, vmap it over goals, grad its cost."""
    planner = MPPI(samples=8, iterations=2, anchor_end=True)
    problem = path_problem(PathCost())
    start = jnp.asarray(START, jnp.float32)

    def plan_cost(goal, key):
        params = PathParams(rmap, start, goal)
        return planner.plan(problem, params, start, straight_line(start, goal, 4), key).cost

    goals = jnp.asarray([GOAL, GOAL + np.array([0.0, 0.1, 0.0])], jnp.float32)
    keys = jax.random.split(jax.random.key(0), 2)
    costs = jax.jit(jax.vmap(plan_cost))(goals, keys)
    assert costs.shape == (2,) and np.all(np.isfinite(np.asarray(costs)))
    one = jax.jit(plan_cost)(goals[1], keys[1])  # batched equals one at a time
    np.testing.assert_allclose(np.asarray(costs[1]), np.asarray(one), rtol=1e-5)
    grad = jax.jit(jax.grad(plan_cost))(goals[0], keys[0])
    assert grad.shape == (3,) and np.all(np.isfinite(np.asarray(grad)))


@pytest.mark.slow
def test_own_dynamics_and_summed_cost():
    """A double integrator in 2-D (the user's world model) driven to a target: every
    planner lowers the cost well below doing nothing, the gradient planner near zero."""
    target = jnp.array([1.0, -0.5])

    def dynamics(params, x, u, t):  # x = (position, velocity), u = acceleration
        pos, vel = x[:2], x[2:]
        vel = vel + params["dt"] * u
        return jnp.concatenate([pos + params["dt"] * vel, vel])

    step = lambda p, x, u, t: 1e-3 * jnp.sum(u**2)  # noqa: E731
    terminal = lambda p, x: jnp.sum((x[:2] - p["target"]) ** 2) + jnp.sum(x[2:] ** 2)  # noqa: E731
    problem = Problem(summed(step, terminal), dynamics=dynamics)
    params = dict(dt=jnp.float32(0.1), target=target)
    x0, u0 = jnp.zeros(4), jnp.zeros((20, 2))
    idle = float(terminal(params, x0))
    key = jax.random.key(0)
    for planner in (
        MPPI(samples=64, iterations=8, noise=2.0, temperature=0.05),
        CEM(samples=64, iterations=8, elites=8, noise=2.0),
        GradientPlanner(steps=150, restarts=1, learning_rate=0.5),
    ):
        out = jax.jit(planner.plan)(problem, params, x0, u0, key)
        assert float(out.cost) < 0.3 * idle, planner
    assert float(out.cost) < 0.02 * idle  # the gradient planner on a smooth problem

    # the velocity integrator of jaxrisk.plan: positions follow the controls
    velocity = Problem(summed(step), integrator(0.5))
    states = jax.jit(lambda u: rollout(velocity, None, jnp.zeros(2), u))(jnp.ones((3, 2)))
    np.testing.assert_allclose(np.asarray(states), [[0.5, 0.5], [1.0, 1.0], [1.5, 1.5]])


@pytest.mark.slow
def test_a_nan_cost_never_wins():
    """Candidates whose cost is NaN (a corrupt rollout) are never chosen or averaged in."""

    def cost(params, states, controls):
        c = jnp.sum((states - 1.0) ** 2)
        return jnp.where(states[0, 0] > 0.5, jnp.nan, c)  # the region nearer the optimum

    problem = Problem(cost)
    for planner in PLANNERS.values():
        out = jax.jit(planner.plan)(
            problem, None, jnp.zeros(1), jnp.zeros((4, 1)), jax.random.key(1)
        )
        assert np.isfinite(float(out.cost))
        assert float(out.states[0, 0]) <= 0.5
        assert np.all(np.isfinite(np.asarray(out.states)))


@pytest.mark.slow
def test_multi_held_map_plans_the_chosen_object():
    two = hazard_map(m=2)
    # object 1 has nothing to fear anywhere
    two = dataclasses.replace(two, prior=two.prior.at[1].set(1.0), ctrl=two.ctrl.at[1].set(1.0))
    out0 = plan_path(two, START, GOAL, planner=PLANNERS["gradient"], horizon=HORIZON, held=0)
    out1 = plan_path(two, START, GOAL, planner=PLANNERS["gradient"], horizon=HORIZON, held=1)
    line = straight_line(jnp.asarray(START, jnp.float32), jnp.asarray(GOAL, jnp.float32), HORIZON)
    # with no hazard the straight line is optimal: the plan stays near it
    assert np.abs(np.asarray(out1.states) - np.asarray(line)).max() < 0.05
    assert np.abs(np.asarray(out0.states) - np.asarray(line)).max() > 0.1
    with pytest.raises(ValueError, match="m = 2"):
        PathCost()(PathParams(two, jnp.asarray(START), jnp.asarray(GOAL)), line, line)


@pytest.mark.slow
@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(start=[-3.0, 0.0, 0.05]), r"start \[-3.0, 0.0, 0.05\] is outside the map's bounds"),
        (dict(goal=[0.4, np.nan, 0.05]), "goal must be finite"),
        (dict(goal=[0.4, 0.0]), r"goal must be 3 numbers"),
        (dict(held=1), r"held index must be in \[0, 1\)"),
        (dict(horizon=0), "horizon must be an int"),
        (dict(constraint="wall"), "constraint must be one of"),
        (dict(alpha=1.5), r"alpha must be in \(0, 1\)"),
    ],
)
def test_bad_input_is_named(rmap, kwargs, match):
    args = dict(start=START, goal=GOAL) | kwargs
    start, goal = args.pop("start"), args.pop("goal")
    with pytest.raises(ValueError, match=match):
        plan_path(rmap, start, goal, planner=PLANNERS["mppi"], **args)


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: MPPI(samples=1), r"MPPI.samples must be an int ≥ 2, got 1"),
        (lambda: MPPI(temperature=0.0), r"MPPI.temperature must be > 0"),
        (lambda: CEM(samples=8, elites=9), r"CEM.elites must be in \[1, N\]"),
        (lambda: MPPI(knots=1), r"MPPI.knots must be None or an int ≥ 2"),
        (lambda: GradientPlanner(steps=0), r"GradientPlanner.steps must be an int ≥ 1"),
        (lambda: PathCost(goal=-1.0), r"PathCost.goal must be a finite number ≥ 0"),
        (lambda: Problem(cost=3), r"Problem.cost must be a function"),
    ],
)
def test_bad_planner_settings_are_named(make, match):
    with pytest.raises((ValueError, TypeError), match=match):
        make()


@pytest.mark.slow
def test_projection_leaves_every_ball_and_keeps_outside_points(rmap):
    """Waypoints in and around the hazard's overlapping α-balls: after the projection all
    are outside the union (clearance ≥ 0); those already outside do not move."""
    buffer = buffer_radii(rmap, 0.1)
    params = PathParams(rmap, jnp.asarray(START), jnp.asarray(GOAL), buffer)
    rng = np.random.default_rng(0)
    x = jnp.asarray(rng.uniform([-0.2, -0.2, -0.1], [0.2, 0.2, 0.1], size=(400, 3)), jnp.float32)
    before = np.asarray(clearance(rmap, buffer, x[:, None]))[:, 0]
    assert (before < 0).sum() > 50 and (before > 0).sum() > 50
    moved = jax.jit(ClearProjection())(params, x)
    after = np.asarray(clearance(rmap, buffer, moved[:, None]))[:, 0]
    assert after.min() >= -1e-6
    outside = before > 0
    np.testing.assert_array_equal(np.asarray(moved)[outside], np.asarray(x)[outside])
    with pytest.raises(ValueError, match="ClearProjection.rounds must be an int ≥ 1"):
        ClearProjection(rounds=0)

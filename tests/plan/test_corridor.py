"""The corridor planner: polytope geometry against float64 references, the Bézier algebra
against numerical integration, random scenes where the continuous curve stays outside every
ball, the degenerate inputs, and risk in the loop."""

import dataclasses
import math

import hypothesis.strategies as st
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from jaxrisk.plan import curves, seeds
from jaxrisk.plan.corridor import CorridorPlanner, plan_corridor
from jaxrisk.plan.polytopes import Balls, corridor, host_float64, hull_bound
from jaxrisk.plan.smooth import CurveConfig, solve

LO, HI = np.array([-0.6, -0.6, 0.2]), np.array([0.6, 0.6, 1.4])


def _balls(rng, count: int, low=0.01, high=0.06) -> Balls:
    centres = rng.uniform(LO + 0.1, HI - 0.1, size=(count, 3))
    radii = rng.uniform(low, high, count)
    return Balls(jnp.asarray(centres, jnp.float32), jnp.asarray(radii, jnp.float32),
                 jnp.ones(count, bool))  # fmt: skip


def _reference_gap(a, b, c, r):
    """float64: the distance from c to the segment [a, b] minus r, by dense sampling and
    the closed form (they must agree)."""
    t = np.linspace(0, 1, 20001)[:, None]
    sampled = np.min(np.linalg.norm(a + t * (b - a) - c, axis=-1))
    u = np.clip((c - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1)
    exact = np.linalg.norm(a + u * (b - a) - c)
    assert abs(sampled - exact) < 1e-4
    return exact - r


_corridor = jax.jit(corridor, static_argnames=("max_planes", "margin"))


@pytest.mark.slow
@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**16), margin=st.sampled_from([0.0, 0.01]))
def test_every_plane_contains_its_segment_and_excludes_every_ball(seed, margin):
    rng = np.random.default_rng(seed)
    balls = _balls(rng, 40)
    a, b = np.array([-0.5, -0.5, 0.25]), np.array([0.5, 0.45, 1.35])
    path = np.array([a, 0.5 * (a + b) + rng.normal(0, 0.05, 3), b])
    gaps = [
        min(_reference_gap(p, q, c, r) for c, r in zip(np.asarray(balls.centres, np.float64),
                                                         np.asarray(balls.radii, np.float64),
                                                         strict=True))
        for p, q in zip(path[:-1], path[1:], strict=True)
    ]  # fmt: skip
    if min(gaps) <= margin + 1e-4:
        return  # a blocked seed has no corridor (the planner searches instead)
    cor = _corridor(jnp.asarray(path, jnp.float32), balls, jnp.asarray(LO, jnp.float32),
                    jnp.asarray(HI, jnp.float32), max_planes=48, margin=margin)  # fmt: skip
    assert not np.asarray(cor.left).any()
    centres = np.asarray(balls.centres, np.float64)
    radii = np.asarray(balls.radii, np.float64)
    for s in range(2):
        n = np.asarray(cor.normals[s], np.float64)
        d = np.asarray(cor.offsets[s], np.float64)
        t = np.linspace(0, 1, 101)[:, None]
        seg = path[s] + t * (path[s + 1] - path[s])
        assert np.all(seg @ n.T <= d + 1e-6)  # the segment is inside every plane
        real = np.asarray(cor.ball[s]) >= 0
        # every ball lies wholly beyond at least one ball plane, by at least the margin
        beyond = centres @ n[real].T - radii[:, None] - d[real]
        assert np.all(beyond.max(axis=1) >= margin - 1e-5)
        norms = np.linalg.norm(n[real], axis=-1)
        np.testing.assert_allclose(norms, 1.0, atol=1e-5)


def test_jerk_energy_and_continuity_against_numerical_integration():
    rng = np.random.default_rng(0)
    n, times = 5, np.array([0.7, 1.3, 1.0])
    ctrl = rng.normal(size=(3, n + 1))  # one coordinate
    q = curves.jerk_matrix(n, times)
    s = np.linspace(0, 1, 4001)
    total = 0.0
    for i, t in enumerate(times):
        three = jnp.asarray(np.stack([ctrl[i]] * 3, -1), jnp.float32)
        jerk = np.asarray(curves.bezier_points(three, jnp.asarray(s), 3))[:, 0] / t**3
        total += np.trapezoid(jerk.astype(np.float64) ** 2, s) * t
    z = ctrl.reshape(-1)
    np.testing.assert_allclose(z @ q @ z, total, rtol=2e-3)
    rows = curves.continuity(n, times)
    assert rows.shape == (2 * 3 + 4, 3 * (n + 1))
    # a curve that rests at both ends and is C² at the joins satisfies every row:
    # one quintic over the whole span, cut into the three pieces
    span = np.concatenate([[0], np.cumsum(times)])
    poly = np.polynomial.Polynomial([0, 0, 0, 10, -15, 6])  # rest-to-rest, t ∈ [0, 1]
    total_t = span[-1]
    pieces = []
    for i in range(3):
        # control points of the restriction: fit the degree-5 Bernstein form
        u = np.linspace(0, 1, 12)
        k = np.arange(n + 1)  # float64 Bernstein basis, written out
        binom = np.array([math.comb(n, i) for i in k], np.float64)
        basis = binom * u[:, None] ** k * (1 - u[:, None]) ** (n - k)
        values = poly((span[i] + u * times[i]) / total_t)
        pieces.append(np.linalg.lstsq(basis, values, rcond=None)[0])
    np.testing.assert_allclose(rows @ np.concatenate(pieces), 0, atol=1e-9)


@pytest.mark.slow
@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**16), count=st.integers(0, 60))
def test_random_scenes_give_curves_outside_every_ball(seed, count):
    """Hypothesis: in random fields of balls the solved curve's every sampled point has
    clearance ≥ 0 and the hull bound — the certificate — is ≥ 0 (margin 0)."""
    rng = np.random.default_rng(seed)
    balls = _balls(rng, max(count, 1))
    if count == 0:
        balls = dataclasses.replace(balls, usable=jnp.zeros(1, bool))
    start, goal = np.array([-0.5, -0.5, 0.25]), np.array([0.5, 0.5, 1.35])
    if min(seeds.clearance_at(np.stack([start, goal]), balls)) <= 0:
        return
    try:
        path, _ = seeds.seed_path(start, goal, balls, LO, HI, 6, 0.0, 12)
    except ValueError:
        return  # no free path on the grid
    cor = _corridor(jnp.asarray(path, jnp.float32), balls, jnp.asarray(LO, jnp.float32),
                    jnp.asarray(HI, jnp.float32), max_planes=64, margin=0.0)  # fmt: skip
    if np.asarray(cor.left).any():
        return
    out = solve(cor, path, CurveConfig())
    ctrl = out["ctrl"]
    np.testing.assert_allclose(ctrl[0, 0], start, atol=1e-6)
    np.testing.assert_allclose(ctrl[-1, -1], goal, atol=1e-6)
    ctrl32 = jnp.asarray(ctrl, jnp.float32)
    dense = np.asarray(curves.bezier_points(ctrl32, jnp.linspace(0, 1, 200)))
    clearance = seeds.clearance_at(dense.reshape(-1, 3), balls)
    assert clearance.min() >= -1e-6
    bound = hull_bound(host_float64(cor), ctrl, host_float64(balls))
    assert bound.min() >= 0 and bound.min() <= clearance.min() + 1e-6  # a true lower bound


@pytest.fixture(scope="module")
def small_map(bundle):
    from jaxrisk import PointSet, ScoreConfig, build_risk_map, held_objects

    rng = np.random.default_rng(3)
    cents = np.asarray(bundle.object_lut.centroids)
    feats = cents[rng.integers(0, len(cents), size=(4, 5))] + 0.2 * rng.normal(size=(4, 5, 32))
    depth = np.full((16, 20), 1.0, np.float32)
    return build_risk_map(
        bundle, feats.astype(np.float32), depth, held_objects(bundle, ["solo cup"]),
        intrinsics=np.array([20.0, 20.0, 10.0, 8.0], np.float32),
        points=PointSet("cells"), config=ScoreConfig(),
    )  # fmt: skip


@pytest.mark.slow
def test_the_planner_certifies_its_curve_on_a_map(small_map):
    start, goal = np.array([-0.4, -0.3, 0.62]), np.array([0.4, 0.3, 0.65])
    plan = plan_corridor(small_map, start, goal, planner=CorridorPlanner(pieces=8, margin=0.01))
    assert plan.certified and plan.clearance_bound >= 0.01 - 1e-6
    assert plan.clearance_sampled >= plan.clearance_bound - 1e-6
    np.testing.assert_allclose(plan.samples["position"][0], start, atol=1e-5)
    np.testing.assert_allclose(plan.samples["position"][-1], goal, atol=1e-5)
    np.testing.assert_allclose(plan.samples["velocity"][[0, -1]], 0, atol=1e-5)
    dt = np.diff(plan.samples["time"])
    assert np.allclose(dt[:-1], 0.02) and 0 < dt[-1] <= 0.02 + 1e-9
    assert plan.result.states.shape == (8, 3) and plan.ctrl.shape == (8, 6, 3)
    # the velocity is the derivative of the position (finite differences)
    pos, vel = plan.samples["position"], plan.samples["velocity"]
    np.testing.assert_allclose(np.diff(pos, axis=0) / dt[:, None], 0.5 * (vel[1:] + vel[:-1]),
                               atol=2e-3)  # fmt: skip


@pytest.mark.slow
def test_degenerate_inputs(small_map):
    from jaxrisk.maps.buffer import buffer_radii
    from jaxrisk.plan.polytopes import balls_of

    balls = balls_of(small_map, buffer_radii(small_map, 0.1))
    use = np.flatnonzero(np.asarray(balls.usable) & (np.asarray(balls.radii) > 0.02))
    inside = np.asarray(balls.centres[use[0]], np.float64)
    goal = np.array([0.4, 0.3, 0.65])
    with pytest.raises(ValueError, match=r"start .* is inside the α-ball of point .*--snap"):
        plan_corridor(small_map, inside, goal)
    snapped = plan_corridor(small_map, inside, goal, planner=CorridorPlanner(snap=True))
    assert snapped.certified and "start moved" in snapped.notes[0]
    stay = plan_corridor(small_map, goal, goal)
    assert stay.seed_kind == "stay" and stay.length == 0 and len(stay.samples["time"]) == 1
    with pytest.raises(ValueError, match="outside the map's bounds"):
        plan_corridor(small_map, np.array([9.0, 0, 1]), goal)
    with pytest.raises(ValueError, match="every point of the map is never safe"):
        plan_corridor(small_map, goal, goal + 0.01, alpha=0.999)
    for bad in (dict(pieces=0), dict(margin=-1.0), dict(speed=0.0), dict(max_planes=True)):
        with pytest.raises(ValueError, match="CorridorPlanner"):
            CorridorPlanner(**bad)


def test_a_corridor_that_cannot_exist_names_the_blocking_ball():
    # a wall of balls across the whole box between start and goal
    ys, zs = np.meshgrid(np.linspace(-0.6, 0.6, 13), np.linspace(0.2, 1.4, 13))
    centres = np.stack([np.zeros(ys.size), ys.ravel(), zs.ravel()], -1)
    balls = Balls(jnp.asarray(centres, jnp.float32), jnp.full(ys.size, 0.08, jnp.float32),
                  jnp.ones(ys.size, bool))  # fmt: skip
    blocked = r"no path from start to goal .* blocked by ball \d+.*the corridor cannot exist"
    with pytest.raises(ValueError, match=blocked):
        seeds.seed_path(np.array([-0.5, 0, 0.8]), np.array([0.5, 0, 0.8]), balls, LO, HI, 8,
                        0.0, 16)  # fmt: skip


@pytest.mark.slow
def test_risk_in_the_loop_never_takes_a_riskier_curve(small_map):
    start, goal = np.array([-0.4, -0.3, 0.62]), np.array([0.4, 0.3, 0.65])
    paper = plan_corridor(small_map, start, goal, planner=CorridorPlanner(pieces=6))
    risky = CorridorPlanner(pieces=6, curve=CurveConfig(risk_weight=5.0, risk_steps=3))
    aware = plan_corridor(small_map, start, goal, planner=risky)
    from jaxrisk.plan.costs import held_object
    from jaxrisk.plan.smooth import curve_risk, durations

    assert aware.certified and paper.certified
    history = np.asarray(aware.result.history)
    assert len(history) == 4 and history.min() < history[0]  # the risk steps helped
    # the paper's curve is jerk-optimal, so the kept curve's risk term is no higher
    risk = curve_risk(held_object(small_map, 0), 8)
    r_paper = risk(paper.ctrl, durations(paper.seed))[0]
    r_aware = risk(aware.ctrl, durations(aware.seed))[0]
    assert r_aware < r_paper
    # both run at the asked mean speed along their own curve (a longer curve takes longer)
    for plan in (paper, aware):
        assert plan.length / float(np.sum(plan.durations)) == pytest.approx(0.2, rel=0.01)


@pytest.mark.slow
def test_the_corridor_stages_compose_with_jit():
    """corridor → certify is one jittable program of pytrees, and equals the host's
    float64 certificate to float32 precision."""
    from jaxrisk.plan.corridor_result import certify

    rng = np.random.default_rng(5)
    balls = _balls(rng, 30)
    path = np.array([[-0.5, -0.5, 0.25], [0.0, 0.4, 0.5], [0.5, 0.5, 1.35]])
    if seeds.blocked(path, balls, 0.0) is not None:
        path, _ = seeds.seed_path(path[0], path[-1], balls, LO, HI, 2, 0.0, 16)
    lo, hi = jnp.asarray(LO, jnp.float32), jnp.asarray(HI, jnp.float32)

    @jax.jit
    def program(path, ctrl):
        polytopes = corridor(path, balls, lo, hi, 48, 0.0)
        return certify(polytopes, ctrl, balls)

    cor = corridor(jnp.asarray(path, jnp.float32), balls, lo, hi, 48, 0.0)
    ctrl = solve(cor, path)["ctrl"]
    traced = program(jnp.asarray(path, jnp.float32), jnp.asarray(ctrl, jnp.float32))
    reference = certify(host_float64(cor), ctrl, host_float64(balls))
    for key in ("bound", "sampled"):
        np.testing.assert_allclose(np.asarray(traced[key]), reference[key], atol=2e-5)


@pytest.mark.slow
def test_the_corridor_stages_vmap_and_differentiate():
    """corridor vmaps over a batch of seed paths (each equal to its own call), and the hull
    bound has a finite gradient in the control points (it is a max/min of affine terms)."""
    import jax

    rng = np.random.default_rng(7)
    balls = _balls(rng, 20)
    lo, hi = jnp.asarray(LO, jnp.float32), jnp.asarray(HI, jnp.float32)
    paths = jnp.asarray(rng.uniform(LO + 0.05, HI - 0.05, size=(3, 4, 3)), jnp.float32)
    many = jax.vmap(lambda p: corridor(p, balls, lo, hi, 16, 0.0))(paths)
    for i in range(3):
        one = corridor(paths[i], balls, lo, hi, 16, 0.0)
        np.testing.assert_allclose(np.asarray(many.offsets[i]), np.asarray(one.offsets), atol=1e-6)
        np.testing.assert_array_equal(np.asarray(many.ball[i]), np.asarray(one.ball))
    cor = corridor(paths[0], balls, lo, hi, 16, 0.0)
    ctrl = jnp.broadcast_to(paths[0][:-1, None], (3, 6, 3)) + 0.01
    grad = jax.grad(lambda c: jnp.min(hull_bound(cor, c, balls)))(ctrl)
    assert grad.shape == ctrl.shape and np.isfinite(np.asarray(grad)).all()
    assert np.abs(np.asarray(grad)).max() > 0  # the binding control point moves the bound


@pytest.mark.slow
def test_a_corrupt_map_has_no_safe_position(small_map):
    from jaxrisk.maps.buffer import buffer_radii
    from jaxrisk.plan.polytopes import balls_of

    bad = dataclasses.replace(small_map, corrupt=jnp.asarray(True))
    balls = balls_of(bad, buffer_radii(bad, 0.1))
    assert np.isinf(np.asarray(balls.radii)[np.asarray(bad.weight) > 0]).all()
    with pytest.raises(ValueError, match="corrupt"):
        plan_corridor(bad, np.array([-0.4, -0.3, 0.62]), np.array([0.4, 0.3, 0.65]))


@pytest.mark.slow
def test_the_search_grid_spreads_its_cells_over_a_thin_slab():
    step, shape = seeds.grid_shape([-0.65, -0.5, 0.95], [0.65, 0.5, 0.97], 32)
    assert 32**3 <= np.prod(shape) <= 1.5 * 32**3 and shape[2] == 3  # 2 cm / ~0.9 cm
    assert step == pytest.approx((1.3 * 1.0 * 0.02 / 32**3) ** (1 / 3), rel=1e-9)
    step, shape = seeds.grid_shape([-0.65, -0.5, 0.96], [0.65, 0.5, 0.96], 32)  # no thickness
    assert shape[2] == 1 and step == pytest.approx((1.3 * 1.0 / 32**3) ** 0.5, rel=1e-9)
    assert seeds.grid_shape([0, 0, 0], [1, 1, 1], 16) == (
        pytest.approx(1 / 16),
        pytest.approx([16] * 3),
    )
    # two big balls 3 cm apart across the way: the path goes through the gap, as a
    # demonstrator does — not around both (a grid of 32 cells per side closed the gap)
    r, gap, z = 0.3, 0.03, 0.96
    centres = np.array([[0.0, r + gap / 2, z], [0.0, -(r + gap / 2), z]])
    balls = Balls(jnp.asarray(centres, jnp.float32), jnp.full(2, r), jnp.ones(2, bool))
    lo, hi = np.array([-0.65, -0.7, z - 0.01]), np.array([0.65, 0.7, z + 0.01])
    start, goal = np.array([-0.5, 0.25, z]), np.array([0.5, -0.25, z])
    assert seeds.blocked(np.stack([start, goal]), balls, 0.0) is not None
    path, how = seeds.seed_path(start, goal, balls, lo, hi, 8, 0.0, 32)
    assert how == "search" and seeds.blocked(path, balls, 0.0) is None
    length = np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1))
    assert length < 1.25  # through the gap (the way around both is over 1.6 m)


@pytest.mark.parametrize("threshold", [0.0, 0.013])
def test_the_grids_free_cells_are_every_pairs_clearance_bit_for_bit(threshold):
    rng = np.random.default_rng(3)
    n = 200
    centres = np.c_[rng.uniform(-0.6, 0.6, n), rng.uniform(-0.5, 0.5, n), rng.uniform(0.9, 1.0, n)]
    radii = rng.uniform(0, 0.15, n)
    radii[:3] = [0.0, np.inf, 0.05]  # a point ball, a ball that is all of space, an unusable one
    usable = np.ones(n, bool)
    usable[1:3] = [False, False]
    balls = Balls(jnp.asarray(centres), jnp.asarray(radii), jnp.asarray(usable))
    axes = [np.linspace(-0.7, 0.7, 41), np.linspace(-0.55, 0.55, 33), np.array([0.94, 0.96])]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1)
    free = seeds.clear_cells(grid, axes, balls, threshold)
    every = seeds.clearance_at(grid.reshape(-1, 3), balls).reshape(free.shape) > threshold
    assert 0.05 < free.mean() < 0.95
    np.testing.assert_array_equal(free, every)
    usable[1] = True  # the ball of all space blocks every cell
    all_space = Balls(jnp.asarray(centres), jnp.asarray(radii), jnp.asarray(usable))
    assert not seeds.clear_cells(grid, axes, all_space, threshold).any()


@pytest.mark.parametrize("pieces", [4, 32, 64])
def test_a_free_corridors_curve_is_the_minimum_jerk_straight_line(pieces):
    """Nothing in the way: the QP's optimum is the rest-to-rest minimum-jerk line, jerk
    720 D²/T⁵ in closed form, whatever the pieces (a solver stopped on its absolute
    tolerances gives a longer, jerkier curve)."""
    a, b = np.array([-0.4, -0.3, 0.8]), np.array([0.35, 0.2, 0.8])
    seed = a + np.linspace(0, 1, pieces + 1)[:, None] * (b - a)
    nothing = Balls(jnp.zeros((1, 3)), jnp.zeros(1), jnp.zeros(1, bool))
    cor = _corridor(jnp.asarray(seed, jnp.float32), nothing, jnp.asarray(LO, jnp.float32),
                    jnp.asarray(HI, jnp.float32), max_planes=4, margin=0.0)  # fmt: skip
    out = solve(jax.device_get(cor), seed, CurveConfig())
    total = float(np.sum(out["times"]))
    d = float(np.linalg.norm(b - a))
    np.testing.assert_allclose(out["jerk"], 720 * d**2 / total**5, rtol=1e-4)
    ctrl = out["ctrl"].reshape(-1, 3)
    off = np.linalg.norm(np.cross(ctrl - a, (b - a) / d), axis=-1)
    assert off.max() < 1e-6  # every control point on the line

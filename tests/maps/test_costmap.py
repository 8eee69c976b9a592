"""The risk costmap: node values are the map's, interpolation against a float64 trilinear
reference, the upper bound outside the box, invalid steps, jit/vmap/grad, planning on it."""

import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrisk import (
    CostMap,
    FrameMean,
    ScoreConfig,
    build_costmap,
    build_risk_map,
    costmap_trajectory_values,
    held_objects,
)
from jaxrisk.core.budget import BudgetError, memory_budget
from jaxrisk.core.values import EMPTY_RISK
from jaxrisk.maps.costmap import costmap_frame_values
from jaxrisk.maps.query import map_frame_values
from jaxrisk.plan import MPPI, PathCost, PathParams, plan_path
from jaxrisk.plan.costs import map_bounds
from tests.helpers import trilinear64

K = np.array([14.0, 12.0, 5.5, 4.0], np.float32)
RES = 0.12


@pytest.fixture(scope="module")
def rmap(bundle):
    rng = np.random.default_rng(4)
    cents = np.asarray(bundle.object_lut.centroids)
    feats = cents[rng.integers(0, len(cents), size=(3, 4))] + 0.2 * rng.normal(size=(3, 4, 32))
    yy, xx = np.mgrid[0:10, 0:13]
    depth = (0.8 + 0.02 * xx + 0.01 * yy).astype(np.float32)  # a smooth tilted table
    config = ScoreConfig(frame_stat=FrameMean())
    return build_risk_map(
        bundle,
        feats.astype(np.float32),
        depth,
        held_objects(bundle, ["solo cup", "knife"]),
        intrinsics=K,
        config=config,
    )


@pytest.fixture(scope="module")
def cmap(rmap):
    return build_costmap(rmap, RES, levels=0)  # every node exact


@pytest.mark.slow
def test_nodes_hold_the_maps_values_and_queries_interpolate_them(rmap, cmap):
    assert isinstance(cmap, CostMap) and cmap.m == 2 and cmap.covers
    nodes = cmap.nodes().reshape(-1, 3)
    pick = np.random.default_rng(0).choice(len(nodes), 64, replace=False)
    at = np.repeat(nodes[pick][:, None], 2, axis=1)  # [64, m, 3]
    exact = np.asarray(map_frame_values(rmap, at).values)
    node = np.asarray(cmap.values).reshape(2, -1)[:, pick].T
    np.testing.assert_allclose(node, exact, atol=1e-6)
    np.testing.assert_allclose(np.asarray(costmap_frame_values(cmap, at).values), node, atol=1e-5)
    lo, hi = cmap.bounds()
    x = np.random.default_rng(1).uniform(lo, hi, size=(200, 2, 3)).astype(np.float32)
    got = costmap_frame_values(cmap, x)
    assert bool(np.all(got.valid))
    for i in range(2):
        ref = trilinear64(np.asarray(cmap.values[i], np.float64), cmap.origin, RES, x[:, i])
        np.testing.assert_allclose(np.asarray(got.values)[:, i], ref, atol=2e-6)


@pytest.mark.slow
def test_coarse_to_fine_stays_within_tolerance_of_every_node(rmap, cmap):
    refined = build_costmap(rmap, RES, levels=2, tolerance=0.002)
    n = cmap.shape
    assert all(a >= b for a, b in zip(refined.shape, n, strict=True))  # may grow a little
    got = np.asarray(refined.values)[:, : n[0], : n[1], : n[2]]
    assert np.abs(got - np.asarray(cmap.values)).max() < 0.005
    loose = build_costmap(rmap, RES, levels=2, tolerance=0.5)  # interpolates almost all
    assert np.abs(np.asarray(loose.values)[:, : n[0], : n[1], : n[2]] - cmap.values).max() > 1e-4


@pytest.mark.slow
def test_finer_grids_approach_the_exact_map(rmap):
    lo, hi = map_bounds(rmap)  # the points ± D (the grids reach past it)
    x = np.random.default_rng(2).uniform(lo, hi, size=(300, 2, 3)).astype(np.float32)
    exact = np.asarray(map_frame_values(rmap, x).values)
    errors = [
        np.abs(np.asarray(costmap_frame_values(build_costmap(rmap, r), x).values) - exact).max()
        for r in (0.2, 0.05)
    ]
    assert errors[1] < errors[0] / 2 and errors[1] < 0.01, errors


@pytest.mark.slow
def test_outside_the_box_the_nearest_face_is_an_upper_bound(rmap, cmap):
    lo, hi = cmap.bounds()
    rng = np.random.default_rng(3)
    far = rng.uniform(lo - 1.0, hi + 1.0, size=(300, 2, 3)).astype(np.float32)
    outside = np.any((far < lo) | (far > hi), axis=-1)
    assert outside.mean() > 0.5
    got = costmap_frame_values(cmap, far)
    exact = np.asarray(map_frame_values(rmap, far).values)
    face = np.clip(far, lo, hi)
    at_face = np.asarray(map_frame_values(rmap, face).values)  # the exact value on the face
    assert bool(np.all(got.valid))
    assert np.all(at_face[outside] >= exact[outside] - 1e-6)  # risk only falls beyond reach
    np.testing.assert_allclose(
        np.asarray(got.values), np.asarray(costmap_frame_values(cmap, face).values), atol=1e-6
    )


@pytest.mark.slow
def test_invalid_steps_are_never_safer(rmap, cmap):
    lo, hi = cmap.bounds()
    mid = (lo + hi) / 2
    traj = np.tile(mid.astype(np.float32), (2, 3, 2, 1))  # [N=2, T=3, m=2, 3]
    traj[1, 1, 0] = np.nan
    clean = costmap_trajectory_values(cmap, jnp.asarray(traj[:1])).trajectory_values
    run = jax.jit(costmap_trajectory_values)(cmap, jnp.asarray(traj).at[1, 1, 0].set(jnp.nan))
    assert not bool(run.frame_valid[1, 1, 0]) and float(run.frame_values[1, 1, 0]) == EMPTY_RISK
    assert float(run.trajectory_values[1, 0]) > float(clean[0, 0])
    assert np.isfinite(np.asarray(run.trajectory_values)).all()
    small = build_costmap(rmap, RES, bounds=(mid - 0.2, mid + 0.2))  # cuts through the field
    assert not small.covers
    out = costmap_frame_values(small, jnp.asarray(np.stack([mid, mid + 0.5])[:, None].repeat(2, 1)))
    assert np.asarray(out.valid).tolist() == [[True, True], [False, False]]
    assert np.asarray(out.values)[1].tolist() == [EMPTY_RISK, EMPTY_RISK]
    bad = CostMap(cmap.values, cmap.origin, cmap.resolution, cmap.config, corrupt=jnp.array(True))
    assert np.all(np.asarray(costmap_frame_values(bad, traj[0, :1]).values) == EMPTY_RISK)
    holes = CostMap(jnp.full_like(cmap.values, jnp.nan), cmap.origin, cmap.resolution, cmap.config)
    x = jnp.asarray(traj[:1])
    hole = costmap_trajectory_values(holes, x)
    assert np.all(np.asarray(hole.frame_values) == EMPTY_RISK)  # never safer, never NaN
    g = jax.grad(lambda x: jnp.sum(costmap_trajectory_values(holes, x).trajectory_values))(x)
    assert bool(jnp.all(jnp.isfinite(g)))


@pytest.mark.slow
def test_a_plane_costmap_is_the_maps_value_at_that_height(rmap):
    z = 0.55
    plane = build_costmap(rmap, RES, height=z, levels=0)
    assert plane.shape[2] == 1 and plane.plane == 2
    nodes = plane.nodes().reshape(-1, 3)[:40]
    at = np.repeat(nodes[:, None], 2, axis=1)
    node_values = np.asarray(costmap_frame_values(plane, at).values)
    exact = np.asarray(map_frame_values(rmap, at).values)
    np.testing.assert_allclose(node_values, exact, atol=1e-5)
    lifted = at.copy()
    lifted[..., 2] += 0.3  # a 2-D costmap holds at any height
    np.testing.assert_allclose(costmap_frame_values(plane, lifted).values, node_values)


@pytest.mark.slow
def test_jit_vmap_grad_inside_a_users_program(cmap):
    lo, hi = cmap.bounds()
    rng = np.random.default_rng(5)
    x = jnp.asarray(rng.uniform(lo + 0.1, hi - 0.1, size=(4, 5, 2, 3)).astype(np.float32))

    def total(c, x):
        return jnp.sum(costmap_trajectory_values(c, x).trajectory_values)

    g = jax.jit(jax.grad(total, argnums=1))(cmap, x)
    assert g.shape == x.shape and bool(jnp.all(jnp.isfinite(g))) and float(jnp.abs(g).max()) > 0
    eps = 1e-3  # piecewise linear: a small central difference inside a cell is the slope
    e = jnp.zeros_like(x).at[0, 0, 0, 0].set(eps)
    fd = (total(cmap, x + e) - total(cmap, x - e)) / (2 * eps)
    np.testing.assert_allclose(float(g[0, 0, 0, 0]), float(fd), rtol=0.05, atol=1e-3)
    two = jax.tree.map(lambda a, b: jnp.stack([a, b]), cmap, cmap)  # a batch of costmaps
    both = jax.vmap(lambda c: costmap_trajectory_values(c, x).trajectory_values)(two)
    one = costmap_trajectory_values(cmap, x).trajectory_values
    np.testing.assert_allclose(both[0], one, atol=1e-6)


@pytest.mark.slow
def test_planners_take_a_costmap(rmap, cmap):
    lo, hi = cmap.bounds()
    start = ((lo + hi) / 2 + np.array([-0.3, 0, 0])).astype(np.float32)
    goal = start + np.array([0.6, 0.0, 0.0], np.float32)
    plan = plan_path(cmap, start, goal, planner=MPPI(samples=16, iterations=2), horizon=6)
    assert plan.states.shape == (6, 3) and bool(jnp.all(jnp.isfinite(plan.states)))
    assert float(np.linalg.norm(np.asarray(plan.states[-1]) - goal)) < 0.05
    params = PathParams(cmap.held_object(0), jnp.asarray(start), jnp.asarray(goal))
    assert np.isfinite(float(jax.jit(PathCost())(params, plan.states, plan.states)))
    with pytest.raises(ValueError, match="α-balls need the risk map"):
        plan_path(cmap, start, goal, alpha=0.1)


@pytest.mark.slow
def test_bad_input(rmap, cmap):
    for res in (0, -0.1, float("nan"), "4cm"):
        with pytest.raises(ValueError, match="resolution"):
            build_costmap(rmap, res)
    with pytest.raises(ValueError, match="lo < hi"):
        build_costmap(rmap, 0.1, bounds=((0, 0, 0), (1, -1, 1)))
    with pytest.raises(BudgetError, match="nodes at 0.0001 m would take about"):
        build_costmap(rmap, 1e-4)  # before any node is computed
    with memory_budget("10MiB"), pytest.raises(BudgetError, match="memory budget of 10 MiB"):
        build_costmap(rmap, 0.01)
    with pytest.raises(ValueError, match="not finer than the costmap's box"):
        build_costmap(rmap, 100.0)  # one cell: nothing a planner could use
    with pytest.raises(ValueError, match="axis"):
        build_costmap(rmap, 0.1, height=0.5, axis=3)
    with pytest.raises(TypeError, match="RiskMap"):
        build_costmap(cmap, 0.1)
    with pytest.raises(TypeError, match="outside jax.jit"):
        jax.jit(lambda r: build_costmap(r, 0.1).values)(rmap)
    with pytest.raises(ValueError, match=r"m = 2 held objects, got shape \(4, 1, 3\)"):
        costmap_frame_values(cmap, np.zeros((4, 1, 3), np.float32))
    with pytest.raises(ValueError, match=r"\[N, T, m, 3\]"):
        costmap_trajectory_values(cmap, np.zeros((4, 2, 3), np.float32))


@pytest.mark.slow
def test_the_two_stage_plan_is_costed_on_the_exact_map(rmap, cmap):
    from jaxrisk.plan.costs import held_object

    lo, hi = cmap.bounds()
    start = ((lo + hi) / 2 + np.array([-0.3, 0, 0])).astype(np.float32)
    goal = start + np.array([0.6, 0.1, 0.0], np.float32)
    mppi = MPPI(samples=16, iterations=2)
    fast = plan_path(cmap, start, goal, planner=mppi, horizon=6)
    both = plan_path(cmap, start, goal, planner=mppi, horizon=6, exact=rmap, rerank=8)
    params = PathParams(held_object(rmap, 0), jnp.asarray(start), jnp.asarray(goal))
    exact_cost = lambda s: float(PathCost()(params, s, s))  # noqa: E731
    assert float(both.cost) == pytest.approx(exact_cost(both.states), rel=1e-5)
    assert float(both.cost) <= exact_cost(fast.states) + 1e-6
    with pytest.raises(TypeError, match="two-stage"):
        plan_path(rmap, start, goal, exact=rmap)


@pytest.mark.slow
def test_export_for_map_server_npz_and_pictures(cmap, tmp_path):
    from jaxrisk.writers.costmaps import export_costmap

    out = tmp_path / "cm"
    z = float(cmap.origin[2]) + 3 * RES
    files = export_costmap(cmap, out, ["solo cup", "solo cup"], height=z + 0.01, frame="camera")
    assert sorted(files) == sorted(os.listdir(out))
    assert {"solo_cup.pgm", "solo_cup-2.yaml", "solo_cup-2.png", "costmap.npz"} <= set(files)
    raw = (out / "solo_cup.pgm").read_bytes()
    header, pixels = raw.split(b"\n", 3)[:3], raw.split(b"\n", 3)[3]
    nx, ny = cmap.shape[:2]
    assert header == [b"P5", f"{nx} {ny}".encode(), b"255"]
    image = np.frombuffer(pixels, np.uint8).reshape(ny, nx)
    layer = np.asarray(cmap.values[0, :, :, 3])  # [nx, ny] at the nearest layer
    np.testing.assert_array_equal(image[::-1].T, np.round(255 * (1 - layer)).astype(np.uint8))
    doc = (out / "solo_cup.yaml").read_text()
    ox, oy = float(cmap.origin[0]) - RES / 2, float(cmap.origin[1]) - RES / 2  # cell corner
    assert "image: solo_cup.pgm" in doc and "negate: 0" in doc and "mode: scale" in doc
    assert f"origin: [{ox!r}, {oy!r}, 0.0]" in doc and f"resolution: {RES!r}" in doc
    with np.load(out / "costmap.npz") as f:
        np.testing.assert_array_equal(f["values"], np.asarray(cmap.values))
        assert str(f["frame"]) == "camera" and f["held_names"].tolist() == ["solo cup"] * 2
        assert float(f["resolution"]) == pytest.approx(RES) and int(f["plane"]) == -1
    export_costmap(cmap, out, ["a", "b"], height=z)  # an earlier costmap set is replaced
    assert "a.pgm" in os.listdir(out) and "solo_cup.pgm" not in os.listdir(out)
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep")
    with pytest.raises(ValueError):
        export_costmap(cmap, tmp_path / "mine", ["a", "b"], height=z)
    assert os.listdir(tmp_path / "mine") == ["notes.txt"]
    with pytest.raises(ValueError, match="height"):
        export_costmap(cmap, tmp_path / "x", ["a", "b"])
    with pytest.raises(ValueError, match="thresholds"):
        export_costmap(cmap, tmp_path / "x", ["a", "b"], height=z, free=0.7, occupied=0.6)
    with pytest.raises(ValueError, match="held_names"):
        export_costmap(cmap, tmp_path / "x", ["a"], height=z)
    assert not (tmp_path / "x").exists()

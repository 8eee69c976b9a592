"""The cost to go against a float64 Dijkstra written here (heapq over the same 8-connected
grid), the octile distance where the risk is 0, bilinear reads inside and distance beyond
the grid, jit/vmap/grad, and the terminal term of the imagined cost."""

import heapq

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrisk import ScoreConfig
from jaxrisk.maps.costmap import CostMap
from jaxrisk.plan import CostToGo, ImaginedCost, cost_to_go, to_go_at

RES = 0.05
ORIGIN = np.array([-0.2, -0.1, 0.3], np.float32)


def costmap(risk: np.ndarray, plane: int | None = 2) -> CostMap:
    values = jnp.asarray(np.asarray(risk, np.float32)[None, :, :, None])
    return CostMap(values, jnp.asarray(ORIGIN), RES, ScoreConfig(), plane=plane)


def reference(risk: np.ndarray, goal: tuple[int, int], beta: float) -> np.ndarray:
    """float64 Dijkstra from node ``goal`` over the 8 neighbours, edge ℓ·(1 + β·mean risk)."""
    nx, ny = risk.shape
    best = np.full((nx, ny), np.inf)
    best[goal] = 0.0
    queue = [(0.0, goal)]
    while queue:
        d, (i, j) = heapq.heappop(queue)
        if d > best[i, j]:
            continue
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                a, b = i + di, j + dj
                if (di, dj) == (0, 0) or not (0 <= a < nx and 0 <= b < ny):
                    continue
                step = RES * np.hypot(di, dj) * (1 + beta * 0.5 * (risk[i, j] + risk[a, b]))
                if d + step < best[a, b]:
                    best[a, b] = d + step
                    heapq.heappush(queue, (d + step, (a, b)))
    return best


def test_no_risk_is_the_octile_distance():
    field = cost_to_go(costmap(np.zeros((9, 7))), ORIGIN[:2] + RES * np.array([3, 2]))
    i, j = np.mgrid[0:9, 0:7]
    dx, dy = np.abs(i - 3), np.abs(j - 2)
    octile = RES * (np.maximum(dx, dy) + (np.sqrt(2) - 1) * np.minimum(dx, dy))
    np.testing.assert_allclose(np.asarray(field.values), octile, atol=1e-6)


def test_risk_weighted_paths_equal_a_float64_dijkstra():
    rng = np.random.default_rng(0)
    risk = rng.uniform(0, 0.3, size=(11, 8))
    risk[5, :6] = 1.0  # a wall with a gap at its end
    goal = ORIGIN[:2] + RES * np.array([8.2, 1.9])  # nearest node (8, 2)
    field = cost_to_go(costmap(risk), goal, risk_weight=4.0)
    np.testing.assert_allclose(np.asarray(field.values), reference(risk, (8, 2), 4.0), rtol=1e-5)
    # behind the wall, the way round costs more than the straight distance
    straight = RES * np.hypot(8 - 2, 2 - 2)
    assert float(field.values[2, 2]) > 1.2 * straight


def test_reads_are_bilinear_inside_and_add_the_distance_beyond():
    values = np.arange(12, dtype=np.float32).reshape(4, 3) ** 1.5
    field = CostToGo(jnp.asarray(values), jnp.asarray(ORIGIN[:2]), RES)
    at = lambda i, j: ORIGIN[:2] + RES * np.array([i, j], np.float32)  # noqa: E731
    np.testing.assert_allclose(to_go_at(field, jnp.asarray(at(2, 1))), values[2, 1], rtol=1e-6)
    mid = float(to_go_at(field, jnp.asarray(at(1.5, 0.25))))
    want = np.interp(0.25, [0, 1], [np.interp(0.5, [0, 1], values[1:3, 0]),
                                    np.interp(0.5, [0, 1], values[1:3, 1])])  # fmt: skip
    np.testing.assert_allclose(mid, want, rtol=1e-5)
    beyond = float(to_go_at(field, jnp.asarray(at(-2.0, 1.0))))  # 2 nodes before node (0, 1)
    np.testing.assert_allclose(beyond, values[0, 1] + 2 * RES, rtol=1e-5)
    # a third coordinate is ignored; jit, vmap and grad (finite, inside and beyond)
    points = jnp.asarray([[*at(1.3, 0.7), 0.4], [*at(5.0, 4.0), 0.4]])
    many = jax.jit(jax.vmap(lambda p: to_go_at(field, p)))(points)
    np.testing.assert_allclose(many, [to_go_at(field, p) for p in points], rtol=1e-6)
    grads = jax.vmap(jax.grad(lambda p: to_go_at(field, p)))(points)
    assert bool(jnp.all(jnp.isfinite(grads)))
    assert float(grads[1, 0]) > 0  # beyond the grid's far x face the cost grows with x


def test_bad_input_names_itself():
    with pytest.raises(ValueError, match="2-D costmap flat in z"):
        cost_to_go(costmap(np.zeros((4, 4)), plane=None), [0, 0])
    with pytest.raises(ValueError, match="goal must be 2 or 3 finite"):
        cost_to_go(costmap(np.zeros((4, 4))), [0.0, np.nan])
    with pytest.raises(ValueError, match="risk_weight must be a finite number ≥ 0"):
        cost_to_go(costmap(np.zeros((4, 4))), [0, 0], risk_weight=-1.0)
    with pytest.raises(ValueError, match="ImaginedCost.to_go_weight must be"):
        ImaginedCost(lambda s, u: None, to_go_weight=np.inf)


def test_non_finite_risk_counts_as_the_riskiest():
    risk = np.zeros((6, 6))
    risk[2, 2] = np.nan
    field = cost_to_go(costmap(risk), ORIGIN[:2], risk_weight=2.0)
    want = reference(np.where(np.isnan(risk), 1.0, risk), (0, 0), 2.0)
    np.testing.assert_allclose(np.asarray(field.values), want, rtol=1e-5)

"""The cost to go: from every point of a plane, the cheapest way to the goal on a costmap.

A receding-horizon planner sees a few steps ahead; behind a hazard it may find every
short candidate worse than standing still. :func:`cost_to_go` gives it the rest of the
way: on a 2-D :class:`~jaxrisk.maps.costmap.CostMap` (a risk map's frame value at one
height, built once from an observation), the least cost of reaching the goal from each
node over the 8-connected grid, an edge of length ℓ between nodes of risk r₁, r₂ costing

    ℓ · (1 + β · (r₁ + r₂) / 2)

(β = ``risk_weight``: how far out of its way the held object goes to stay where the risk
is low; β = 0 is the grid's path length to the goal). Dijkstra on the host
(``scipy.sparse.csgraph``), once per costmap and goal. :func:`to_go_at` reads it at any
position, bilinearly (piecewise linear, jittable, vmappable, differentiable); outside the
grid it is the value at the nearest point of the grid plus the distance to it.

Used in :class:`~jaxrisk.plan.imagined.ImaginedCost` (``to_go_weight``) as the goal
distance along the way round the hazards: the imagined frames judge the next steps (what
moves), the costmap of the first frame the way beyond them.
"""

from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from jaxrisk.core import checks
from jaxrisk.core.values import EMPTY_RISK
from jaxrisk.maps.costmap import CostMap

# the 8 neighbours' offsets, each edge once (the graph is undirected)
_EDGES = ((1, 0), (0, 1), (1, 1), (1, -1))


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class CostToGo:
    """The cost to go on a plane's grid (a pytree).

    Attributes:
        values: ``[nx, ny]`` the least cost from each node to the goal (metres of path,
            weighted by risk).
        origin: ``[2]`` the (x, y) of node (0, 0), metres.
        resolution: node spacing, metres (static).
    """

    values: jax.Array
    origin: jax.Array
    resolution: float = field(metadata=dict(static=True))


def cost_to_go(cmap: CostMap, goal, *, risk_weight: float = 10.0, held: int = 0) -> CostToGo:
    """The :class:`CostToGo` of ``goal`` on the 2-D costmap ``cmap`` (host side).

    Args:
        cmap: a costmap flat in z (:func:`~jaxrisk.maps.build_costmap` with ``height``).
        goal: ``[2]`` or ``[3]`` where the held object should end (x, y are used; the
            node nearest it, within the grid, is where the cost is 0).
        risk_weight: β ≥ 0 of the edge cost.
        held: which of the costmap's held objects.

    Raises:
        ValueError: a 3-D costmap, a bad goal, β or held index.
    """
    if not isinstance(cmap, CostMap):
        raise TypeError(f"cmap must be a jaxrisk CostMap, got {type(cmap).__name__}")
    if cmap.plane != 2:
        raise ValueError(
            "cost_to_go needs a 2-D costmap flat in z (build_costmap(rmap, height=z)), got "
            f"{'a 3-D costmap' if cmap.plane is None else f'one flat along axis {cmap.plane}'}"
        )
    goal = np.asarray(goal, np.float64).ravel()
    if goal.shape not in ((2,), (3,)) or not np.all(np.isfinite(goal)):
        raise ValueError(f"goal must be 2 or 3 finite coordinates, got {goal.tolist()}")
    beta = risk_weight
    if isinstance(beta, bool) or not isinstance(beta, int | float) or not 0 <= beta < np.inf:
        raise ValueError(f"risk_weight must be a finite number ≥ 0, got {beta!r}")
    if not 0 <= held < cmap.m:
        raise ValueError(f"held index must be in [0, {cmap.m}), got {held}")
    if not checks.concrete(cmap.values):
        raise TypeError("cost_to_go runs on the host: call it outside jax.jit/vmap")
    risk = np.asarray(cmap.values[held, :, :, 0], np.float64)
    risk = np.where(np.isfinite(risk), np.clip(risk, 0.0, 1.0), EMPTY_RISK)
    if cmap.corrupt is not None and bool(cmap.corrupt):
        risk = np.full_like(risk, EMPTY_RISK)  # a corrupt map: every node the riskiest
    nx, ny = risk.shape
    index = np.arange(nx * ny).reshape(nx, ny)
    rows, cols, costs = [], [], []
    for dx, dy in _EDGES:
        a = index[max(0, -dx) : nx - max(0, dx), max(0, -dy) : ny - max(0, dy)]
        b = index[max(0, dx) : nx + min(0, dx), max(0, dy) : ny + min(0, dy)]
        length = cmap.resolution * np.hypot(dx, dy)
        mean = 0.5 * (risk.ravel()[a.ravel()] + risk.ravel()[b.ravel()])
        rows.append(a.ravel()), cols.append(b.ravel())
        costs.append(length * (1.0 + beta * mean))
    rows, cols, costs = (np.concatenate(x) for x in (rows, cols, costs))
    graph = coo_matrix((costs, (rows, cols)), shape=(nx * ny, nx * ny)).tocsr()
    origin = np.asarray(cmap.origin, np.float64)[:2]
    node = np.clip(np.rint((goal[:2] - origin) / cmap.resolution), 0, [nx - 1, ny - 1])
    values = dijkstra(graph, directed=False, indices=int(index[int(node[0]), int(node[1])]))
    return CostToGo(
        jnp.asarray(values.reshape(nx, ny), jnp.float32),
        jnp.asarray(origin, jnp.float32),
        float(cmap.resolution),
    )


def to_go_at(field: CostToGo, position: jax.Array) -> jax.Array:
    """The cost to go at positions ``[..., d ≥ 2]`` (x, y used) → ``[...]``: bilinear
    between nodes; outside the grid, the value at the nearest grid point plus the
    distance to it. Pure: jit, vmap and grad it."""
    size = jnp.asarray(field.values.shape, jnp.float32)
    u = (position[..., :2] - field.origin) / field.resolution
    inside = jnp.clip(u, 0.0, size - 1)
    squared = jnp.sum((u - inside) ** 2, axis=-1)
    safe = jnp.where(squared > 0, squared, 1.0)  # a finite gradient inside the grid
    beyond = field.resolution * jnp.where(squared > 0, jnp.sqrt(safe), 0.0)
    i0 = jnp.clip(jnp.floor(inside), 0.0, jnp.maximum(size - 2, 0.0))
    f = inside - i0
    i0 = i0.astype(jnp.int32)
    i1 = jnp.minimum(i0 + 1, jnp.asarray(field.values.shape, jnp.int32) - 1)
    v = field.values
    top = v[i0[..., 0], i0[..., 1]] * (1 - f[..., 1]) + v[i0[..., 0], i1[..., 1]] * f[..., 1]
    bottom = v[i1[..., 0], i0[..., 1]] * (1 - f[..., 1]) + v[i1[..., 0], i1[..., 1]] * f[..., 1]
    return top * (1 - f[..., 0]) + bottom * f[..., 0] + beyond

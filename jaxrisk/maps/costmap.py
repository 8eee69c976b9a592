"""The risk costmap: a risk map's frame value on a regular grid, queried by interpolation.

A :class:`~jaxrisk.maps.riskmap.RiskMap` query scores every scene point for every held
position (distances, Bernstein sums, a weighted selection): exact, but a planner that
scores thousands of rollouts per step pays that each time. :func:`build_costmap`
evaluates the map's frame value (its ``frame_stat``, the paper's P75 by default) once per
node of a regular 3-D grid — or of a 2-D grid at one height — and queries interpolate it
trilinearly: a few gathers per position, differentiable (piecewise linear), jittable and
vmappable, with the same :class:`~jaxrisk.core.results.ScoreResult` as the map.

Outside the grid. The default box is the map's points ± the likelihood range D: on and
beyond its faces every point is at least D away, where each point's risk only falls with
distance (g is at its end value, h' rises), so the value at the nearest face is an upper
bound there, and a query outside is answered with it (clamped). A box of the user's own
may cut through the field: a position outside it is then a step of risk EMPTY_RISK (1),
reported invalid but counted, like a non-finite one — never a safer value.
"""

from dataclasses import dataclass, field, replace

import jax
import jax.numpy as jnp
import numpy as np

from jaxrisk.core import checks
from jaxrisk.core.config import ScoreConfig
from jaxrisk.core.results import ScoreResult
from jaxrisk.core.values import EMPTY_RISK
from jaxrisk.maps.query import StepValues, steps_result


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class CostMap:
    """Frame values of ``m`` held objects on a regular grid (a pytree).

    Attributes:
        values: ``[m, nx, ny, nz]`` the frame value with the held object at each node
            (``nz = 1`` for a 2-D costmap: the value at ``height``, used at any height).
        origin: ``[3]`` world position of node (0, 0, 0), metres.
        resolution: node spacing, metres (static).
        config: the map's :class:`~jaxrisk.ScoreConfig` (its trajectory statistic is the
            one queries use; its frame statistic is the one the values hold) (static).
        covers: the grid spans the map's points ± D, so a position outside it takes the
            nearest face's value (an upper bound); otherwise it is an invalid step (static).
        plane: ``None`` for 3-D; for a 2-D costmap the axis it is flat in (static).
        corrupt: scalar bool, as :attr:`RiskMap.corrupt`: every query is then invalid at
            EMPTY_RISK.
    """

    values: jax.Array
    origin: jax.Array
    resolution: float = field(metadata=dict(static=True))
    config: ScoreConfig = field(metadata=dict(static=True))
    covers: bool = field(default=True, metadata=dict(static=True))
    plane: int | None = field(default=None, metadata=dict(static=True))
    corrupt: jax.Array | None = None

    @property
    def m(self) -> int:
        return int(self.values.shape[0])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The box the nodes span, ``(lo, hi)``; a 2-D costmap is unbounded along its
        plane's axis (host)."""
        lo = np.asarray(self.origin, np.float64)
        hi = lo + (np.asarray(self.shape) - 1) * self.resolution
        if self.plane is not None:
            lo[self.plane], hi[self.plane] = -np.inf, np.inf
        return lo, hi

    def held_object(self, index: int) -> "CostMap":
        """The costmap of held object ``index`` alone (``m = 1``)."""
        if not 0 <= index < self.m:
            raise ValueError(f"held index must be in [0, {self.m}), got {index}")
        return replace(self, values=self.values[index : index + 1])

    @property
    def shape(self) -> tuple[int, int, int]:
        """Nodes per axis ``(nx, ny, nz)``."""
        return tuple(int(s) for s in self.values.shape[1:])

    def nodes(self) -> np.ndarray:
        """World positions of every node, ``[nx, ny, nz, 3]`` (host)."""
        return node_positions(np.asarray(self.origin), self.shape, self.resolution)


def node_positions(origin, count, resolution: float) -> np.ndarray:
    """World positions of a grid's nodes, ``[nx, ny, nz, 3]`` float32 (host)."""
    axes = [np.arange(n, dtype=np.float64) * resolution for n in count]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    return (grid + np.asarray(origin, np.float64)).astype(np.float32)


def _interpolate(cmap: CostMap, x: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Trilinear value ``[m]`` at held positions ``[m, 3]`` (finite) and inside-ness."""
    u = (x - cmap.origin) / cmap.resolution  # [m, 3] continuous node index
    size = jnp.asarray(cmap.shape, jnp.float32)
    within = (u >= -1e-4) & (u <= size - 1 + 1e-4)
    if cmap.plane is not None:  # a 2-D costmap holds at any height
        within = within | (jnp.arange(3) == cmap.plane)
    inside = jnp.all(within, axis=-1)
    u = jnp.clip(u, 0.0, size - 1)
    i0 = jnp.clip(jnp.floor(u), 0.0, jnp.maximum(size - 2, 0.0))
    f = u - i0  # [m, 3] in [0, 1]
    i0 = i0.astype(jnp.int32)
    i1 = jnp.minimum(i0 + 1, jnp.asarray(cmap.shape, jnp.int32) - 1)

    def one(values, a, b, f):  # values [nx, ny, nz]; a, b [3] corner indices; f [3]
        total = 0.0
        for cx in (0, 1):
            for cy in (0, 1):
                for cz in (0, 1):
                    idx = tuple(jnp.where(c, b[k], a[k]) for k, c in enumerate((cx, cy, cz)))
                    w = 1.0
                    for k, c in enumerate((cx, cy, cz)):
                        w = w * (f[k] if c else 1.0 - f[k])
                    total = total + w * values[idx]
        return total

    # a node that is not finite (a costmap made by hand) counts as the riskiest value
    values = jnp.where(jnp.isfinite(cmap.values), cmap.values, EMPTY_RISK)
    return jax.vmap(one)(values, i0, i1, f), inside


def _grid_step(cmap: CostMap, position: jax.Array) -> dict:
    finite = jnp.all(jnp.isfinite(position), axis=-1)
    value, inside = _interpolate(cmap, jnp.where(finite[:, None], position, 0.0))
    sound = True if cmap.corrupt is None else ~cmap.corrupt
    ok = finite & sound & (inside | cmap.covers)
    return dict(
        values=jnp.where(ok, value, EMPTY_RISK),
        valid=ok,
        counted=jnp.ones_like(finite),
    )


def _grid_steps(cmap: CostMap, positions: jax.Array) -> dict:
    lead = positions.shape[:-2]
    flat = positions.reshape(-1, *positions.shape[-2:]).astype(jnp.float32)
    out = jax.vmap(lambda x: _grid_step(cmap, x))(flat)
    return jax.tree_util.tree_map(lambda x: x.reshape(*lead, *x.shape[1:]), out)


def costmap_frame_values(cmap: CostMap, positions: jax.Array) -> StepValues:
    """Interpolated frame values of held positions ``[..., m, 3]`` → ``[..., m]``."""
    _check_query(cmap, positions, "positions", "[..., m, 3]")
    return _cost_frame_program(cmap, jnp.asarray(positions))


def costmap_trajectory_values(cmap: CostMap, trajectories: jax.Array) -> ScoreResult:
    """Score candidate rollouts ``[N, T, m, 3]`` on the costmap: the same
    :class:`ScoreResult` as :func:`~jaxrisk.map_trajectory_values`, interpolated."""
    _check_query(cmap, trajectories, "trajectories", "[N, T, m, 3]", ndim=4)
    return _cost_trajectory_program(cmap, jnp.asarray(trajectories))


# compiled once per costmap structure and input shape (as the map's queries): one program
# outside a jit, inlined inside a user's jit, vmap or grad
@jax.jit
def _cost_frame_program(cmap: CostMap, positions: jax.Array) -> StepValues:
    out = _grid_steps(cmap, positions)
    return StepValues(out["values"], out["valid"])


@jax.jit
def _cost_trajectory_program(cmap: CostMap, trajectories: jax.Array) -> ScoreResult:
    return steps_result(_grid_steps(cmap, trajectories), cmap.config.trajectory_stat)


def _check_query(cmap: CostMap, x, name: str, dims: str, ndim: int | None = None) -> None:
    if not isinstance(cmap, CostMap):
        raise TypeError(f"cmap must be a jaxrisk.CostMap, got {type(cmap).__name__}")
    shape = checks.shape(x)
    if ndim is not None:
        checks.floating(name, x, ndim, dims)
    if len(shape) < 2 or shape[-2:] != (cmap.m, 3):
        raise ValueError(
            f"{name} must have shape {dims} with m = {cmap.m} held objects, got shape {shape}"
        )
    if 0 in shape[:-2]:
        raise ValueError(f"{name} must have shape {dims} with at least one of each, got {shape}")
    if not jnp.issubdtype(checks.dtype(x), jnp.floating):
        raise TypeError(f"{name} must be a floating array {dims}, got dtype {checks.dtype(x)}")
    checks.finite(name, x)

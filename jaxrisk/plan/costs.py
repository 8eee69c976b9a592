"""The held-object path problem on a risk map: cost terms, α-ball projection, bounds.

A path is ``T`` waypoints ``[T, 3]`` (world frame, metres) after a fixed start. Its cost

    J = w_r·V(path) + w_g·‖x_T − goal‖² + w_s·T·Σ_t ‖x_t − x_{t−1}‖² + w_c·Σ_t [m − c(x_t)]₊²

is the map's trajectory value V (:func:`~jaxrisk.map_trajectory_values`: the frame
statistic at every waypoint, then the trajectory statistic), the goal distance, the path
energy (T·Σ‖Δx‖² is L² for an evenly spaced straight line of length L, whatever T is),
and, when the parameters carry an α-:class:`~jaxrisk.maps.buffer.Buffer`, a penalty on waypoints
closer than the margin m to the union of α-balls. :class:`ClearProjection` instead moves
every waypoint out of the balls (a projection for the sampling and gradient planners).
"""

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from jaxrisk.core.posterior import point_distance
from jaxrisk.maps.buffer import Buffer, clearance
from jaxrisk.maps.costmap import CostMap, costmap_trajectory_values
from jaxrisk.maps.costmap_build import point_reach
from jaxrisk.maps.query import map_trajectory_values
from jaxrisk.maps.radius import Crossing
from jaxrisk.maps.riskmap import RiskMap


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class PathParams:
    """The data of a path problem (a pytree: a new map or goal is not a new program).

    Attributes:
        rmap: the risk map, for one held object (``m = 1``; see :func:`held_object`), or
            its :class:`~jaxrisk.CostMap` (interpolated values; no buffer).
        start: ``[3]`` where the held object is now.
        goal: ``[3]`` where it should go.
        buffer: optional :func:`~jaxrisk.buffer_radii` of ``rmap``: with it the cost
            penalises entering the α-balls.
    """

    rmap: RiskMap | CostMap
    start: jax.Array
    goal: jax.Array
    buffer: Buffer | None = None


@jax.tree_util.register_static
@dataclass(frozen=True)
class PathCost:
    """Weights of the path cost (static). Call it as ``cost(params, states, controls)``.

    Attributes:
        risk: w_r, on the map's trajectory value (risk in [0, 1]).
        goal: w_g, per m² of final distance to the goal.
        smooth: w_s, per m² of path energy T·Σ‖Δx‖².
        clearance: w_c, per m² of α-ball violation (used only with a buffer).
        margin: m, metres of clearance asked for beyond the balls.
        temperature: None for the exact clearance, s > 0 for its smooth minimum.
    """

    risk: float = 1.0
    goal: float = 100.0
    smooth: float = 0.1
    clearance: float = 1000.0
    margin: float = 0.0
    temperature: float | None = None

    def __post_init__(self):
        for name in ("risk", "goal", "smooth", "clearance", "margin"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and np.isfinite(value) and value >= 0):
                raise ValueError(f"PathCost.{name} must be a finite number ≥ 0, got {value!r}")

    def terms(self, params: PathParams, states: jax.Array) -> dict:
        """Each unweighted term of the cost of waypoints ``states[T, 3]``."""
        rmap = params.rmap
        if rmap.m != 1:
            raise ValueError(
                f"a path problem plans for one held object, the map has m = {rmap.m}: "
                "use jaxrisk.plan.held_object(rmap, i)"
            )
        score = costmap_trajectory_values if isinstance(rmap, CostMap) else map_trajectory_values
        risk = score(rmap, states[None, :, None, :]).trajectory_values[0, 0]
        steps = jnp.diff(jnp.concatenate([params.start[None], states]), axis=0)
        out = dict(
            risk=risk,
            goal=jnp.sum((states[-1] - params.goal) ** 2),
            smooth=states.shape[0] * jnp.sum(steps**2),
        )
        if params.buffer is not None:
            if isinstance(rmap, CostMap):
                raise ValueError("the α-ball buffer needs the risk map's points, not a costmap")
            c = clearance(rmap, params.buffer, states[:, None, :], self.temperature)[:, 0]
            out["clearance"] = jnp.sum(jnp.maximum(self.margin - c, 0.0) ** 2)
        return out

    def __call__(self, params: PathParams, states: jax.Array, controls: jax.Array) -> jax.Array:
        del controls
        weights = dict(risk=self.risk, goal=self.goal, smooth=self.smooth, clearance=self.clearance)
        return sum(weights[k] * v for k, v in self.terms(params, states).items())


@jax.tree_util.register_static
@dataclass(frozen=True)
class ClearProjection:
    """Move every waypoint out of the α-balls: ``project(params, controls[T, 3])``.

    Each of ``rounds`` passes pushes a waypoint radially out of the ball it is deepest
    in, to ``margin`` beyond its surface (balls of never-safe points cannot be left and
    are skipped here; the cost's clearance reports them as −inf). Exact for one ball;
    a few rounds settle overlapping balls. The rounds look at the ``candidates`` balls
    the waypoint is deepest in (or nearest to) at the start, found in one pass over the
    map. Waypoints only: segments between them are not checked.
    """

    margin: float = 0.0
    rounds: int = 8
    candidates: int = 16

    def __post_init__(self):
        if not (isinstance(self.margin, int | float) and self.margin >= 0):
            raise ValueError(f"ClearProjection.margin must be ≥ 0 metres, got {self.margin!r}")
        for name in ("rounds", "candidates"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"ClearProjection.{name} must be an int ≥ 1, got {value!r}")

    def __call__(self, params: PathParams, controls: jax.Array) -> jax.Array:
        if params.buffer is None:
            raise ValueError("ClearProjection needs PathParams.buffer (jaxrisk.buffer_radii)")
        rmap, buffer = params.rmap, params.buffer
        usable = (rmap.weight > 0) & (buffer.status[0] != Crossing.NEVER)
        radius = jnp.where(usable, buffer.radius[0], -jnp.inf) + self.margin
        k = min(self.candidates, rmap.size)

        def push(x):  # [3]
            gap = jnp.where(usable, point_distance(rmap.points, x) - radius, jnp.inf)
            _, near = jax.lax.top_k(-gap, k)
            centres, radii = rmap.points[near], radius[near]  # [k, 3], [k]

            def one(x, _):
                gap = point_distance(centres, x) - radii
                p = jnp.argmin(gap)
                away = x - centres[p]
                norm = jnp.linalg.norm(away)
                up = jnp.array([0.0, 0.0, -1.0])  # out from a ball's centre: towards the camera
                direction = jnp.where(norm > 1e-9, away / jnp.maximum(norm, 1e-9), up)
                x = jnp.where(gap[p] < 0, centres[p] + direction * (radii[p] + 1e-4), x)
                return x, None

            return jax.lax.scan(one, x, None, length=self.rounds)[0]

        finite = jnp.all(jnp.isfinite(controls), axis=-1, keepdims=True)
        return jnp.where(finite, jax.vmap(push)(jnp.where(finite, controls, 0.0)), controls)


def held_object(rmap: RiskMap | CostMap, index: int) -> RiskMap | CostMap:
    """The map (or costmap) of held object ``index`` alone (``m = 1``)."""
    if isinstance(rmap, CostMap):
        return rmap.held_object(index)
    if not 0 <= index < rmap.m:
        raise ValueError(f"held index must be in [0, {rmap.m}), got {index}")
    pick = slice(index, index + 1)
    return RiskMap(
        points=rmap.points,
        ctrl=rmap.ctrl[pick],
        prior=rmap.prior[pick],
        reason=rmap.reason[pick],
        category=rmap.category,
        weight=rmap.weight,
        max_distance=rmap.max_distance,
        config=rmap.config,
        corrupt=rmap.corrupt,
        spread=None if rmap.spread is None else rmap.spread[pick],
    )


def map_bounds(rmap: RiskMap | CostMap) -> tuple[np.ndarray, np.ndarray]:
    """The box ``(lo, hi)`` a path may use: the map's points ± its likelihood range D (a
    costmap: the box its nodes span)."""
    if isinstance(rmap, CostMap):
        return rmap.bounds()
    return point_reach(rmap)


def check_endpoint(name: str, x, bounds: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """A start or goal ``[3]``: finite and inside the map's bounds, else a named error."""
    x = np.asarray(x, np.float64)
    if x.shape != (3,):
        raise ValueError(f"{name} must be 3 numbers (x, y, z) in metres, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} must be finite, got {x.tolist()}")
    lo, hi = bounds
    if np.any(x < lo) or np.any(x > hi):
        box = ", ".join(f"{a:.2f}..{b:.2f}" for a, b in zip(lo, hi, strict=True))
        raise ValueError(
            f"{name} {np.round(x, 3).tolist()} is outside the map's bounds (x, y, z in {box} m: "
            "its points ± the likelihood's range)"
        )
    return x.astype(np.float32)

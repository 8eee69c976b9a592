"""Queries of a :class:`~jaxrisk.maps.riskmap.RiskMap`: risk values for held positions.

r_p(x) = 1 − g_p(‖x − X_p‖) · h'_p(‖x − X_p‖) at every point p, then the map's frame
statistic over the points, weighted by the pixels each stands for: the value of a frame
seen with the held object at x. Every function is pure and works under ``jax.jit``,
``jax.vmap`` and ``jax.grad`` (with respect to positions; the derivative flows through d).

Positions are in the map's world frame, metres. A non-finite position is a step of risk
EMPTY_RISK (1): it is reported invalid, but still counted in its trajectory, so a corrupt
rollout never looks safer than a clean one. A map built from an observation with a
non-finite feature (``RiskMap.corrupt``) answers every query so.
"""

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from jaxrisk.core import checks
from jaxrisk.core.bezier import bezier_cdf
from jaxrisk.core.chunking import chunked
from jaxrisk.core.posterior import attenuated_prior, point_distance, risk, viability
from jaxrisk.core.results import ScoreResult
from jaxrisk.core.sharding import ROLLOUTS, cut, pad_rows
from jaxrisk.core.values import EMPTY_RISK, ranking, trajectory_values
from jaxrisk.maps.riskmap import RiskMap

_RISKS_PER_CHUNK = 2**21


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class StepValues:
    """Values of held positions ``[..., m]``.

    Attributes:
        values: the frame statistic of the map's risk (EMPTY_RISK where not valid).
        valid: position finite and the map has a point.
    """

    values: jax.Array
    valid: jax.Array


def point_risk(rmap: RiskMap, position: jax.Array) -> jax.Array:
    """Risk r_p of every point for held positions ``[m, 3]`` → ``[m, P]`` (finite positions)."""
    config = rmap.config

    def one(ctrl, prior, x):  # [P, n], [P], [3]
        d = point_distance(rmap.points, x)
        g = bezier_cdf(ctrl, d, rmap.max_distance)
        return risk(viability(g, attenuated_prior(prior, d, config.modulation, config.lam)))

    return jax.vmap(one)(rmap.ctrl, rmap.prior, position)


def risk_at_distance(rmap: RiskMap, distance: float) -> jax.Array:
    """Risk ``[m, P]`` of every point for a held object ``distance`` metres from it.

    A position-free picture of the scene's hazards: r_p(d) = 1 − g_p(d) · h'_p(d).
    """
    config = rmap.config
    g = bezier_cdf(rmap.ctrl, jnp.float32(distance), rmap.max_distance)
    return risk(viability(g, attenuated_prior(rmap.prior, distance, config.modulation, config.lam)))


def _step(rmap: RiskMap, position: jax.Array) -> dict:
    """One step: positions ``[m, 3]`` → values and validity ``[m]``."""
    finite = jnp.all(jnp.isfinite(position), axis=-1)
    r = point_risk(rmap, jnp.where(finite[:, None], position, 0.0))
    used = rmap.weight > 0
    values = jax.vmap(lambda x: rmap.config.frame_stat(x, used, rmap.weight))(r)
    nonempty = jnp.any(used)
    sound = True if rmap.corrupt is None else ~rmap.corrupt
    ok = finite & nonempty & sound
    return dict(
        values=jnp.where(ok, values, EMPTY_RISK),
        valid=ok,
        counted=jnp.broadcast_to(nonempty | ~sound, finite.shape),
    )


def _steps(rmap: RiskMap, positions: jax.Array) -> dict:
    lead = positions.shape[:-2]
    flat = positions.reshape(-1, *positions.shape[-2:]).astype(jnp.float32)  # [Q, m, 3]
    # at most queries_per_chunk positions, and ~2²¹ (query, point) risks, per chunk
    size = max(1, min(rmap.config.queries_per_chunk, _RISKS_PER_CHUNK // max(rmap.size, 1)))
    out = chunked(lambda xs: jax.vmap(lambda x: _step(rmap, x))(xs), flat, size)
    return jax.tree_util.tree_map(lambda x: x.reshape(*lead, *x.shape[1:]), out)


def map_frame_values(rmap: RiskMap, positions: jax.Array) -> StepValues:
    """Frame values of held positions ``[..., m, 3]`` (world frame) → ``[..., m]``.

    With a ``pixels`` map of one frame these are the scorer's frame values for the same
    positions (in that frame's camera coordinates when the map has no pose).
    """
    _check_positions(rmap, positions, "positions", "[..., m, 3]")
    return _map_frame_program(rmap, jnp.asarray(positions))


def map_trajectory_values(rmap: RiskMap, trajectories: jax.Array) -> ScoreResult:
    """Score candidate rollouts ``[N, T, m, 3]`` of the held objects through a static scene.

    Returns:
        A :class:`ScoreResult`: ``frame_values``/``frame_valid`` ``[N, T, m]``, the map's
        trajectory statistic ``[N, m]`` and the ranking of the ``N`` candidates per held
        object (safest first).
    """
    _check_positions(rmap, trajectories, "trajectories", "[N, T, m, 3]", ndim=4)
    return _map_trajectory_program(rmap, jnp.asarray(trajectories))


# The queries' programs, compiled once per map structure and input shape: called outside a
# jit (checked inputs), a query runs as one program instead of op by op (~40× faster for
# a planner's batch); inside a user's jit, vmap or grad they are inlined as before.
@jax.jit
def _map_frame_program(rmap: RiskMap, positions: jax.Array) -> StepValues:
    out = _steps(rmap, positions)
    return StepValues(out["values"], out["valid"])


@jax.jit
def _map_trajectory_program(rmap: RiskMap, trajectories: jax.Array) -> ScoreResult:
    return steps_result(_steps(rmap, trajectories), rmap.config.trajectory_stat)


def steps_result(out: dict, stat) -> ScoreResult:
    """Step values ``[N, T, m]`` (``values``, ``valid``, ``counted``) → the rollouts'
    :class:`ScoreResult` under the trajectory statistic ``stat``."""
    traj = trajectory_values(out["values"], out["counted"], stat)
    return ScoreResult(
        frame_values=out["values"],
        frame_valid=out["valid"],
        trajectory_values=traj,
        trajectory_valid=jnp.any(out["counted"], axis=1),
        ranking=ranking(traj),
    )


def _check_positions(rmap: RiskMap, x, name: str, dims: str, ndim: int | None = None) -> None:
    """Shape and dtype at trace time; finiteness of concrete inputs."""
    if not isinstance(rmap, RiskMap):
        raise TypeError(f"rmap must be a jaxrisk.RiskMap, got {type(rmap).__name__}")
    shape = checks.shape(x)
    if ndim is not None:
        checks.floating(name, x, ndim, dims)
    elif len(shape) < 2:
        raise ValueError(f"{name} must have shape {dims} with m = {rmap.m}, got shape {shape}")
    if shape[-2:] != (rmap.m, 3):
        raise ValueError(
            f"{name} must have shape {dims} with m = {rmap.m} held objects, got shape {shape}"
        )
    if 0 in shape[:-2]:
        raise ValueError(
            f"{name} must have shape {dims} with at least one of each, got shape {shape}"
        )
    if not jnp.issubdtype(checks.dtype(x), jnp.floating):
        raise TypeError(f"{name} must be a floating array {dims}, got dtype {checks.dtype(x)}")
    checks.finite(name, x)
    if rmap.size == 0 or (checks.concrete(rmap.weight) and not np.any(np.asarray(rmap.weight) > 0)):
        raise ValueError("the risk map has no points: build it from an observation with depth")


_MAP_VALUES: dict = {}  # one sharded program per mesh


def sharded_map_values(rmap, trajectories, mesh: Mesh) -> ScoreResult:
    """:func:`~jaxrisk.maps.query.map_trajectory_values` with the ``N`` candidate
    rollouts ``[N, T, m, 3]`` split over ``mesh`` (the map replicated); equal to the
    single-device result, ranking included."""
    if isinstance(trajectories, jax.core.Tracer):
        raise ValueError("sharded_map_values is a host-level call: call it outside jit/vmap/grad")
    x = jnp.asarray(trajectories)
    if x.ndim != 4:
        raise ValueError(f"trajectories must be [N, T, m, 3], got shape {tuple(x.shape)}")
    n = int(x.shape[0])
    x = jax.device_put(pad_rows(x, -n % mesh.size), NamedSharding(mesh, P(ROLLOUTS)))
    rmap = jax.device_put(rmap, NamedSharding(mesh, P()))
    if mesh not in _MAP_VALUES:
        local = jax.shard_map(
            map_trajectory_values,
            mesh=mesh,
            in_specs=(P(), P(ROLLOUTS)),
            out_specs=P(ROLLOUTS),
            check_vma=False,
        )
        _MAP_VALUES[mesh] = jax.jit(local)
    return cut(_MAP_VALUES[mesh](rmap, x), n)

"""α-buffers around a risk map's points, and the clearance of a held object to their union.

The paper's planning use (SplatNav): around every scene point p a ball of radius ρ_p, the
smallest distance at which the viability reaches α (0.1 in the paper; :func:`radius_at`);
a trajectory must keep out of the union of the balls. The clearance of a position x is

    c(x) = min_p (‖x − X_p‖ − ρ_p),

positive outside every ball, and differentiable in x almost everywhere; the smooth option
−s·log Σ_p e^{−(‖x − X_p‖ − ρ_p)/s} is differentiable everywhere and never above c(x), so
a constraint c ≥ 0 on it stays safe. Points whose viability never reaches α (radius +∞)
make every position infeasible (c = −∞); so do an empty map, a map built from corrupt
(non-finite) features and a non-finite position.
"""

from dataclasses import dataclass, field

import jax
import jax.numpy as jnp

from jaxrisk.core.posterior import point_distance
from jaxrisk.maps.radius import Crossing, radius_at
from jaxrisk.maps.riskmap import RiskMap


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Buffer:
    """α-buffer radii of a map's points.

    Attributes:
        radius: ``[m, P]`` metres (0: safe at zero distance; +inf: never safe; 0 for the
            map's weight-0 slots, which are not points).
        status: ``[m, P]`` int32 :class:`Crossing` code.
        alpha: the level α (static).
    """

    radius: jax.Array
    status: jax.Array
    alpha: float = field(metadata=dict(static=True))


def buffer_radii(rmap: RiskMap, alpha: float = 0.1) -> Buffer:
    """ρ_p: the smallest d with v_p(d) = g_p(d) · h'_p(d) ≥ α, for every point and held object."""
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    config = rmap.config
    radius, status = radius_at(
        rmap.ctrl, alpha, rmap.max_distance, rmap.prior, config.modulation, config.lam
    )
    used = rmap.weight > 0
    return Buffer(
        jnp.where(used, radius, 0.0),
        jnp.where(used, status, Crossing.AT_ZERO).astype(jnp.int32),
        float(alpha),
    )


def clearance(
    rmap: RiskMap,
    buffer: Buffer,
    position: jax.Array,
    temperature: float | None = None,
) -> jax.Array:
    """Clearance of held positions ``[..., m, 3]`` to the union of balls → ``[..., m]`` metres.

    Args:
        rmap: the map.
        buffer: its :func:`buffer_radii`.
        position: world-frame positions ``[..., m, 3]``.
        temperature: None for the exact minimum; s > 0 (metres) for the smooth minimum.
    """
    if temperature is not None and not temperature > 0:
        raise ValueError(f"temperature must be None or > 0 metres, got {temperature}")
    shape = jnp.shape(position)
    if len(shape) < 2 or shape[-2:] != (rmap.m, 3):
        raise ValueError(
            f"position must have shape [..., m, 3] with m = {rmap.m}, got shape {shape}"
        )
    flat = jnp.reshape(position, (-1, rmap.m, 3))
    out = jax.vmap(lambda x: _step_clearance(rmap, buffer, x, temperature))(flat)
    return out.reshape(shape[:-1])


def trajectory_clearance(
    rmap: RiskMap,
    buffer: Buffer,
    trajectories: jax.Array,
    temperature: float | None = None,
) -> jax.Array:
    """Clearance of whole rollouts ``[N, T, m, 3]`` → ``[N, m]``: the minimum over steps.

    With ``temperature`` the minimum over steps is smooth as well (−s·log Σ_t e^{−c_t/s}).
    """
    if jnp.ndim(trajectories) != 4:
        raise ValueError(
            f"trajectories must have shape [N, T, m, 3], got shape {jnp.shape(trajectories)}"
        )
    steps = clearance(rmap, buffer, trajectories, temperature)  # [N, T, m]
    infeasible = jnp.any(steps == -jnp.inf, axis=1)
    safe = jnp.where(steps == -jnp.inf, 0.0, steps)
    value = _minimum(safe, jnp.ones(steps.shape, bool), temperature, axis=1)
    return jnp.where(infeasible, -jnp.inf, value)


def _step_clearance(rmap: RiskMap, buffer: Buffer, x: jax.Array, temperature) -> jax.Array:
    """One step: positions ``[m, 3]`` → ``[m]``."""
    finite = jnp.all(jnp.isfinite(x), axis=-1)
    used = rmap.weight > 0
    never = jnp.any(used & (buffer.status == Crossing.NEVER), axis=-1)  # [m]
    radius = jnp.where(jnp.isfinite(buffer.radius), buffer.radius, 0.0)
    d = jax.vmap(lambda p: point_distance(rmap.points, p))(jnp.where(finite[:, None], x, 0.0))
    gap = d - radius  # [m, P]
    ok = used & (buffer.status != Crossing.NEVER)
    value = _minimum(gap, jnp.broadcast_to(ok, gap.shape), temperature, axis=-1)
    sound = True if rmap.corrupt is None else ~rmap.corrupt
    feasible = finite & ~never & jnp.any(used) & sound
    return jnp.where(feasible, value, -jnp.inf)


def _minimum(x: jax.Array, use: jax.Array, temperature, axis: int) -> jax.Array:
    """Minimum of ``x`` over ``axis`` where ``use`` (+inf where none); smooth with a temperature."""
    if temperature is None:
        return jnp.min(jnp.where(use, x, jnp.inf), axis=axis)
    z = jnp.where(use, -x / temperature, -jnp.inf)
    top = jax.lax.stop_gradient(jnp.max(z, axis=axis, keepdims=True))
    top = jnp.where(jnp.isfinite(top), top, 0.0)
    total = jnp.sum(jnp.where(use, jnp.exp(z - top), 0.0), axis=axis)
    lse = jnp.log(jnp.where(total > 0, total, 1.0)) + jnp.squeeze(top, axis)
    return jnp.where(total > 0, -temperature * lse, jnp.inf)

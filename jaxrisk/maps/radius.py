"""The buffer radius: the smallest distance at which viability reaches a level α."""

from enum import IntEnum

import jax
import jax.numpy as jnp
from jax import lax

from jaxrisk.core.modes import Modulation, check_mode
from jaxrisk.core.posterior import viability_at

# Bisection halves [0, D] this many times: D * 2**-40 is far below float32 resolution.
_BISECTION_STEPS = 40


class Crossing(IntEnum):
    """How a viability curve meets a level α (see :func:`radius_at`)."""

    CROSSES = 0  # v(0) < α ≤ v(d) for some finite d > 0
    AT_ZERO = 1  # already v(0) ≥ α: radius 0
    NEVER = 2  # v(d) < α for every d: radius +inf


def radius_at(
    ctrl: jax.Array,
    alpha: float,
    max_distance: float,
    prior: jax.Array | float = 1.0,
    modulation: Modulation = "exp",
    lam: float = 0.5,
) -> tuple[jax.Array, jax.Array]:
    """Smallest distance d with v(d) = g(d) · h'(d) ≥ α, solved on the exact curve.

    v is non-decreasing in d (g and h' both are, and both are ≥ 0), so the crossing is
    found by bisection of the Bernstein polynomial on [0, D]; beyond D, g is constant and
    h'(d) = α / ctrl_{n−1} is solved in closed form. With ``prior=1`` this is the crossing
    of the likelihood alone.

    Args:
        ctrl: ``[..., n]`` control values.
        alpha: the level α (the paper's buffer uses 0.1).
        max_distance: D of the model.
        prior: ``[...]`` P(safe) per curve, or a scalar.
        modulation: ``exp`` or ``gauss`` (see :func:`jaxrisk.core.posterior.attenuated_prior`).
        lam: λ of the ``exp`` modulation, in 1/m.

    Returns:
        ``(radius[...], status[...])``: radius in metres (0 for :attr:`Crossing.AT_ZERO`,
        +inf for :attr:`Crossing.NEVER`) and the :class:`Crossing` code as int32.
    """
    check_mode("modulation", modulation, Modulation)
    ctrl = jnp.asarray(ctrl, jnp.float32)
    prior = jnp.broadcast_to(jnp.asarray(prior, jnp.float32), ctrl.shape[:-1])

    def v(d):
        return viability_at(ctrl, prior, d, max_distance, modulation, lam)

    zero = jnp.zeros(ctrl.shape[:-1], jnp.float32)
    at_zero = v(zero) >= alpha
    within = v(zero + max_distance) >= alpha

    def step(_, bounds):
        lo, hi = bounds
        mid = 0.5 * (lo + hi)
        up = v(mid) >= alpha
        return jnp.where(up, lo, mid), jnp.where(up, mid, hi)

    _, inside = lax.fori_loop(0, _BISECTION_STEPS, step, (zero, zero + max_distance))

    # Beyond D: ctrl_last · (1 − decay(d)(1 − h)) ≥ α  ⇔  decay(d) ≤ (1 − α/c) / (1 − h).
    last = ctrl[..., -1]
    reachable = last > alpha
    slack = jnp.where(reachable, 1.0 - alpha / jnp.where(reachable, last, 1.0), 1.0)
    log_ratio = jnp.log(jnp.maximum(1.0 - prior, 1e-30)) - jnp.log(slack)
    if modulation == "exp":
        beyond = log_ratio / lam
    else:
        beyond = jnp.sqrt(jnp.maximum(log_ratio, 0.0))
    beyond = jnp.maximum(beyond, max_distance)

    radius = jnp.where(within, inside, jnp.where(reachable, beyond, jnp.inf))
    radius = jnp.where(at_zero, 0.0, radius)
    status = jnp.where(
        at_zero,
        Crossing.AT_ZERO,
        jnp.where(within | reachable, Crossing.CROSSES, Crossing.NEVER),
    ).astype(jnp.int32)
    return radius, status

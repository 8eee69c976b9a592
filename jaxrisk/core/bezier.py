"""The Bézier CDF over distance: the likelihood g(d) = P(d̂ < d | safe, φ).

g is a Bernstein polynomial of degree n − 1 in t = clip(d / D, 0, 1) with control values
``ctrl[..., n]``; beyond the model's maximum distance D the curve stays at
``ctrl[..., n-1]``.
"""

import math

import jax
import jax.numpy as jnp


def bernstein_basis(t: jax.Array, n: int) -> jax.Array:
    """Bernstein basis of degree n − 1: B_k(t) = C(n−1, k) tᵏ (1 − t)ⁿ⁻¹⁻ᵏ.

    Args:
        t: positions in [0, 1], any shape ``[...]``.
        n: number of control values.

    Returns:
        ``[..., n]`` basis values; each row sums to 1.
    """
    binom = [float(math.comb(n - 1, k)) for k in range(n)]
    # Integer powers by repeated multiplication: exact end points (0**0 == 1) and far
    # cheaper per pixel than pow().
    s = 1.0 - t
    tp, sp = [jnp.ones_like(t)], [jnp.ones_like(t)]
    for _ in range(n - 1):
        tp.append(tp[-1] * t)
        sp.append(sp[-1] * s)
    return jnp.stack([binom[k] * tp[k] * sp[n - 1 - k] for k in range(n)], axis=-1)


def bezier_cdf(ctrl: jax.Array, distance: jax.Array, max_distance: float) -> jax.Array:
    """Likelihood g(d) = Σ_k ctrl_k B_k(clip(d / D, 0, 1)).

    Args:
        ctrl: ``[..., n]`` control values (increasing, inside (0, 1)).
        distance: ``[...]`` distances in metres, broadcastable against ``ctrl[..., 0]``.
        max_distance: D, the distance at which the curve reaches its last control value.

    Returns:
        ``[...]`` CDF values.
    """
    t = jnp.clip(distance / max_distance, 0.0, 1.0)
    return jnp.sum(ctrl * bernstein_basis(t, ctrl.shape[-1]), axis=-1)

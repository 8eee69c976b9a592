"""The Bézier CDF over distance: the likelihood g(d) = P(d̂ < d | safe, φ).

g is a Bernstein polynomial of degree n − 1 in t = clip(d / D, 0, 1) with control values
``ctrl[..., n]``; beyond the model's maximum distance D the curve stays at
``ctrl[..., n-1]``.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np


def _terms(t, n: int, xp) -> list:
    """The n Bernstein terms C(n−1, k) tᵏ (1 − t)ⁿ⁻¹⁻ᵏ as a list of arrays like ``t``.

    Integer powers by repeated multiplication: exact end points (0**0 == 1) and far
    cheaper per pixel than pow().
    """
    s = 1.0 - t
    tp, sp = [xp.ones_like(t)], [xp.ones_like(t)]
    for _ in range(n - 1):
        tp.append(tp[-1] * t)
        sp.append(sp[-1] * s)
    return [float(math.comb(n - 1, k)) * tp[k] * sp[n - 1 - k] for k in range(n)]


def bernstein_basis(t, n: int):
    """Bernstein basis of degree n − 1: B_k(t) = C(n−1, k) tᵏ (1 − t)ⁿ⁻¹⁻ᵏ.

    Args:
        t: positions in [0, 1], any shape ``[...]``: a JAX array (traceable), or a NumPy
            array for the host side (exact fits in float64: the result is NumPy too).
        n: number of control values.

    Returns:
        ``[..., n]`` basis values; each row sums to 1.
    """
    xp = np if isinstance(t, np.ndarray) else jnp
    return xp.stack(_terms(t, n, xp), axis=-1)


def bezier_cdf(
    ctrl: jax.Array, distance: jax.Array, max_distance: float, axis: int = -1
) -> jax.Array:
    """Likelihood g(d) = Σ_k ctrl_k B_k(clip(d / D, 0, 1)).

    Args:
        ctrl: ``[..., n]`` control values (increasing, inside (0, 1)); with ``axis=0``
            planes ``[n, ...]`` (one contiguous plane per control value: the per-pixel
            layout of the scorer).
        distance: ``[...]`` distances in metres, broadcastable against one control value.
        max_distance: D, the distance at which the curve reaches its last control value.
        axis: where the control values are (``-1`` or ``0``).

    Returns:
        ``[...]`` CDF values.

    The sum is written out term by term rather than as a reduction over a stacked basis:
    on CPU that fuses into one elementwise loop, ~10× faster for a risk map's queries, and
    it sidesteps an XLA CPU miscompilation (jax 0.10.2) of the stacked form when its
    result feeds another elementwise op under ``vmap`` (wrong values; see
    ``tests/core/test_bezier.py``).
    """
    if axis not in (0, -1):
        raise ValueError(f"bezier_cdf: axis must be 0 or -1, got {axis}")
    t = jnp.clip(distance / max_distance, 0.0, 1.0)
    n = ctrl.shape[axis]
    term = (lambda k: ctrl[k]) if axis == 0 else (lambda k: ctrl[..., k])
    total = 0.0
    for k, b in enumerate(_terms(t, n, jnp)):
        total = total + term(k) * b
    return total

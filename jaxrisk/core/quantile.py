"""Weighted quantiles of masked values, exact and smooth, both with correct gradients.

A frame's value is a quantile of its valid pixels' risk; a risk map's points stand for
several pixels each, so every statistic here takes optional ``weight[N]`` (pixels per
point): the weighted quantile equals ``numpy.quantile`` of the values repeated ``weight``
times (integer weights; non-integer ones generalise it).

- :func:`masked_quantile`: exact order statistics by selection (counting passes over
  32-bit order keys) instead of a sort, several times faster on CPU; its derivative is the
  interpolation of the selected order statistics' derivatives,
  ∂Q = (1 − f)·∂x₍ₗₒ₎ + f·∂x₍ₕᵢ₎ — the statistic is rebuilt from gathers at the selected
  indices, so ``jax.grad`` gives exactly that (a tie picks one of the tied entries).
- :func:`smooth_quantile`: τ with Σ wᵢ σ((τ − xᵢ)/s) = q Σ wᵢ, smooth in every xᵢ (its
  gradient, by the implicit function theorem, is spread over the entries near τ).
"""

import jax
import jax.numpy as jnp

from jaxrisk.core.modes import EMPTY_RISK


def _order_key(x: jax.Array) -> jax.Array:
    """int32 keys with the order of the float32 values (the radix-sort trick; NaN excluded).

    Signed keys: the comparisons vectorise better on CPU than unsigned ones.
    """
    bits = jax.lax.bitcast_convert_type(x.astype(jnp.float32), jnp.int32)
    return jnp.where(bits < 0, bits ^ jnp.int32(0x7FFFFFFF), bits)


def _counts(valid: jax.Array, weight: jax.Array | None) -> jax.Array:
    """Each entry's weight in the statistic: 0 where invalid."""
    if weight is None:
        return valid.astype(jnp.float32)
    return jnp.where(valid, weight.astype(jnp.float32), 0.0)


def _select(keys: jax.Array, w: jax.Array, k: jax.Array) -> jax.Array:
    """Key of the k-th smallest (0-based) entry of the weighted multiset.

    Bisection on the keys between the smallest and the largest used key, stopping when the
    bracket closes (at most 32 counting passes; ~24 for risks spread over [0.3, 1]).
    """
    used = w > 0
    lo = jnp.min(jnp.where(used, keys, jnp.iinfo(jnp.int32).max))
    hi = jnp.max(jnp.where(used, keys, jnp.iinfo(jnp.int32).min))

    def step(bounds):
        lo, hi = bounds
        # the midpoint in unsigned arithmetic: hi − lo may exceed the int32 range
        mid = lo + ((hi.astype(jnp.uint32) - lo.astype(jnp.uint32)) >> 1).astype(jnp.int32)
        enough = jnp.sum(jnp.where(keys <= mid, w, 0.0)) > k
        return jnp.where(enough, lo, mid + 1), jnp.where(enough, mid, hi)

    lo, _ = jax.lax.while_loop(lambda b: b[0] < b[1], step, (lo, jnp.maximum(lo, hi)))
    return lo


def masked_quantile(
    x: jax.Array, valid: jax.Array, q: float, weight: jax.Array | None = None
) -> jax.Array:
    """``numpy.quantile(x[valid], q)`` (linear interpolation) of 1-D ``x``; EMPTY_RISK if none.

    Args:
        x: ``[N]`` values (NaN only where ``valid`` is false).
        valid: ``[N]`` bool.
        q: the quantile in [0, 1].
        weight: optional ``[N]`` ≥ 0 multiplicities (pixels per point).

    The interpolation position q·(W − 1) is float32: exact in its integer part for a total
    weight W < 2²⁴, its fraction to ~W·2⁻²⁴ (NumPy uses float64).
    """
    w = _counts(valid, weight)
    total = jnp.sum(w)
    pos = q * jnp.maximum(total - 1.0, 0.0)
    lo = jnp.floor(pos)
    frac = jax.lax.stop_gradient(pos - lo)
    keys = _order_key(jax.lax.stop_gradient(x))
    used = w > 0
    key_lo = _select(keys, w, lo)
    # the next order statistic: the same value again if it repeats, else the next larger
    repeats = jnp.sum(jnp.where(keys <= key_lo, w, 0.0)) > lo + 1.0
    larger = jnp.min(jnp.where(used & (keys > key_lo), keys, jnp.iinfo(jnp.int32).max))
    key_hi = jnp.where(repeats | (lo + 1.0 >= total), key_lo, larger)
    # gathers at the selected entries carry the derivative of the order statistics
    x_lo = x[jnp.argmax(used & (keys == key_lo))]
    x_hi = x[jnp.argmax(used & (keys == key_hi))]
    value = x_lo + frac * (x_hi - x_lo)
    return jnp.where(total > 0, value, EMPTY_RISK)


def smooth_quantile(
    x: jax.Array,
    valid: jax.Array,
    q: float,
    bandwidth: float,
    weight: jax.Array | None = None,
) -> jax.Array:
    """The smooth quantile τ: Σ wᵢ σ((τ − xᵢ)/s) = q Σ wᵢ, with s = ``bandwidth``.

    τ is found by bisection (no gradient); its gradient is attached by a Newton step whose
    value is cancelled, τ − (δ − stop_gradient(δ)) with δ = F(τ, x)/F_τ, which gives the
    implicit derivative ∂τ/∂xᵢ = wᵢ σ'ᵢ / Σⱼ wⱼ σ'ⱼ. Tends to the exact quantile as s → 0.
    """
    w = _counts(valid, weight)
    total = jnp.sum(w)
    inv = 1.0 / bandwidth

    def excess(tau, values):  # Σ w σ((τ − x)/s) − q Σ w, increasing in τ
        return jnp.sum(w * jax.nn.sigmoid((tau - values) * inv)) - q * total

    used = w > 0
    values = jnp.where(used, x, 0.0)  # unused entries may hold NaN
    fixed = jax.lax.stop_gradient(values)
    lo0 = jnp.min(jnp.where(used, fixed, jnp.inf)) - 40.0 * bandwidth
    hi0 = jnp.max(jnp.where(used, fixed, -jnp.inf)) + 40.0 * bandwidth

    def step(_, bounds):
        lo, hi = bounds
        mid = 0.5 * (lo + hi)
        up = excess(mid, fixed) > 0
        return jnp.where(up, lo, mid), jnp.where(up, mid, hi)

    lo, hi = jax.lax.fori_loop(
        0, 48, step, (jnp.where(total > 0, lo0, 0.0), jnp.where(total > 0, hi0, 1.0))
    )
    tau = jax.lax.stop_gradient(0.5 * (lo + hi))
    z = jax.nn.sigmoid((tau - fixed) * inv)
    slope = jax.lax.stop_gradient(jnp.sum(w * z * (1.0 - z)) * inv)
    delta = excess(tau, values) / jnp.maximum(slope, 1e-30)
    return jnp.where(total > 0, tau - (delta - jax.lax.stop_gradient(delta)), EMPTY_RISK)

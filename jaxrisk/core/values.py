"""Value signals: a frame's risk statistic over valid pixels, a trajectory's over frames.

Statistics are tiny frozen (hashable, hence static) objects with one pure method, so a
sampler can vmap them and a config can hold them:

- frame statistics map ``(risk[N], valid[N], weight[N] | None)`` to a scalar (default: the
  75th percentile); every one of them has a correct gradient (see :mod:`~jaxrisk.core.values`);
- trajectory reducers map ``(frame_values[t], frame_valid[t])`` to a scalar.

A frame with no valid pixel, and a trajectory with no valid frame, get ``EMPTY_RISK``
(1.0, maximally risky: a planner never prefers what it cannot see) and are flagged invalid;
no NaN is ever produced.

**Weighted quantiles** of masked values, exact and smooth, both with correct gradients.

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

from dataclasses import dataclass
from typing import Protocol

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


@dataclass(frozen=True)
class FrameQuantile:
    """Quantile q of the valid pixels' risk (the paper's value signal: q = 0.75).

    Exact; its gradient interpolates the selected order statistics' gradients.
    """

    q: float = 0.75

    def __post_init__(self):
        if not 0.0 <= self.q <= 1.0:
            raise ValueError(f"FrameQuantile.q must be in [0, 1], got {self.q}")

    def __call__(self, r: jax.Array, valid: jax.Array, weight: jax.Array | None = None):
        return masked_quantile(r, valid, self.q, weight)


@dataclass(frozen=True)
class FrameSmoothQuantile:
    """Smooth quantile q of the valid pixels' risk with kernel width ``bandwidth``.

    The solution τ of Σ wᵢ σ((τ − rᵢ)/s) = q Σ wᵢ: every pixel near the quantile contributes
    to the gradient, which a gradient-based planner may prefer to the exact quantile's
    two-pixel gradient. Within a few ``bandwidth`` of :class:`FrameQuantile`.
    """

    q: float = 0.75
    bandwidth: float = 0.01

    def __post_init__(self):
        if not 0.0 < self.q < 1.0:
            raise ValueError(f"FrameSmoothQuantile.q must be in (0, 1), got {self.q}")
        if not self.bandwidth > 0:
            raise ValueError(f"FrameSmoothQuantile.bandwidth must be > 0, got {self.bandwidth}")

    def __call__(self, r: jax.Array, valid: jax.Array, weight: jax.Array | None = None):
        return smooth_quantile(r, valid, self.q, self.bandwidth, weight)


@dataclass(frozen=True)
class FrameMean:
    """Mean risk over valid pixels (weighted by ``weight`` when given)."""

    def __call__(self, r: jax.Array, valid: jax.Array, weight: jax.Array | None = None):
        w = valid.astype(jnp.float32) if weight is None else jnp.where(valid, weight, 0.0)
        count = jnp.sum(w)
        total = jnp.sum(jnp.where(w > 0, r * w, 0.0))
        return jnp.where(count > 0, total / jnp.where(count > 0, count, 1.0), EMPTY_RISK)


@dataclass(frozen=True)
class FrameMax:
    """Largest risk over valid pixels (entries of weight 0 do not count)."""

    def __call__(self, r: jax.Array, valid: jax.Array, weight: jax.Array | None = None):
        use = valid if weight is None else valid & (weight > 0)
        return jnp.where(jnp.any(use), jnp.max(jnp.where(use, r, -jnp.inf)), EMPTY_RISK)


@dataclass(frozen=True)
class FrameSoftMax:
    """Smooth maximum: T·log(Σ wᵢ e^{rᵢ/T} / Σ wᵢ), between the mean (T → ∞) and the max (T → 0)."""

    temperature: float = 0.05

    def __post_init__(self):
        if not self.temperature > 0:
            raise ValueError(f"FrameSoftMax.temperature must be > 0, got {self.temperature}")

    def __call__(self, r: jax.Array, valid: jax.Array, weight: jax.Array | None = None):
        w = valid.astype(jnp.float32) if weight is None else jnp.where(valid, weight, 0.0)
        use = w > 0
        count = jnp.sum(w)
        z = jnp.where(use, r / self.temperature, -jnp.inf)
        lse = jax.nn.logsumexp(z, b=jnp.where(use, w, 0.0))
        value = self.temperature * (lse - jnp.log(jnp.where(count > 0, count, 1.0)))
        return jnp.where(count > 0, value, EMPTY_RISK)


def _frame_mask(t: int, frames: tuple[int, ...] | None) -> jax.Array:
    if frames is None:
        return jnp.ones(t, bool)
    picked = sorted({f % t for f in frames if -t <= f < t})
    if not picked:
        raise ValueError(f"frame selection {frames} selects no frame of a {t}-frame trajectory")
    return jnp.zeros(t, bool).at[jnp.array(picked)].set(True)


def _check_frames(stat) -> None:
    """``frames`` of a trajectory statistic: None or a tuple of int indices (a list or
    range is taken as its tuple; anything else, such as one int, is refused by name)."""
    frames, owner = stat.frames, type(stat).__name__
    if frames is None:
        return
    if isinstance(frames, list | range):
        frames = tuple(frames)
        object.__setattr__(stat, "frames", frames)
    if not isinstance(frames, tuple) or not all(
        isinstance(f, int) and not isinstance(f, bool) for f in frames
    ):
        raise TypeError(
            f"{owner}.frames must be a tuple of frame indices such as (0, -1) or "
            f"first_last(10), or None for every frame; got {frames!r}"
        )
    if not frames:
        raise ValueError(f"{owner}.frames is empty: give frame indices, or None for every frame")


@dataclass(frozen=True)
class TrajectoryMean:
    """Mean frame value over valid frames, optionally only over ``frames``.

    ``frames`` are indices into the trajectory (negative from the end, duplicates and
    out-of-range indices ignored); see :func:`first_last`.
    """

    frames: tuple[int, ...] | None = None

    def __post_init__(self):
        _check_frames(self)

    def __call__(self, values: jax.Array, valid: jax.Array) -> jax.Array:
        use = valid & _frame_mask(values.shape[-1], self.frames)
        count = jnp.sum(use)
        return jnp.where(
            count > 0, jnp.sum(jnp.where(use, values, 0.0)) / jnp.maximum(count, 1), EMPTY_RISK
        )


@dataclass(frozen=True)
class TrajectoryMax:
    """Worst valid frame."""

    frames: tuple[int, ...] | None = None

    def __post_init__(self):
        _check_frames(self)

    def __call__(self, values: jax.Array, valid: jax.Array) -> jax.Array:
        use = valid & _frame_mask(values.shape[-1], self.frames)
        return jnp.where(jnp.any(use), jnp.max(jnp.where(use, values, -jnp.inf)), EMPTY_RISK)


@dataclass(frozen=True)
class TrajectoryCVaR:
    """Mean of the worst ``ceil(alpha · t_valid)`` valid frames (conditional value at risk)."""

    alpha: float = 0.2
    frames: tuple[int, ...] | None = None

    def __post_init__(self):
        if not 0.0 < self.alpha <= 1.0:
            raise ValueError(f"TrajectoryCVaR.alpha must be in (0, 1], got {self.alpha}")
        _check_frames(self)

    def __call__(self, values: jax.Array, valid: jax.Array) -> jax.Array:
        use = valid & _frame_mask(values.shape[-1], self.frames)
        count = jnp.sum(use)
        worst = jnp.maximum(jnp.ceil(self.alpha * count), 1.0)
        desc = -jnp.sort(-jnp.where(use, values, -jnp.inf))
        keep = jnp.arange(values.shape[-1]) < worst
        total = jnp.sum(jnp.where(keep & jnp.isfinite(desc), desc, 0.0))
        return jnp.where(count > 0, total / worst, EMPTY_RISK)


def first_last(k: int = 10) -> tuple[int, ...]:
    """The paper's frame selection: the first ``k`` and the last ``k`` frames."""
    return tuple(range(k)) + tuple(range(-k, 0))


def ranking(trajectory_values: jax.Array) -> jax.Array:
    """Rollout order by ascending risk: ``[b, m] -> [b, m]`` indices, ties by index."""
    return jnp.argsort(trajectory_values, axis=0, stable=True).astype(jnp.int32)


class FrameStat(Protocol):
    """A frame statistic: ``(risk[N], valid[N], weight[N] | None) -> []``; hashable (static).

    ``weight`` is the number of pixels each entry stands for (a risk map's points); ``None``
    means one each. Entries of weight 0 do not count.
    """

    def __call__(
        self, r: jax.Array, valid: jax.Array, weight: jax.Array | None = None
    ) -> jax.Array: ...


class TrajectoryStat(Protocol):
    """A trajectory reduction: ``(frame_values[t], frame_valid[t]) -> []``; hashable."""

    def __call__(self, values: jax.Array, valid: jax.Array) -> jax.Array: ...


def trajectory_values(
    frame_values: jax.Array, frame_valid: jax.Array, stat: TrajectoryStat
) -> jax.Array:
    """``stat`` applied over t for every (b, m): ``[b, t, m] -> [b, m]``."""
    per = jax.vmap(jax.vmap(stat, in_axes=(1, 1)), in_axes=(0, 0))
    return per(frame_values, frame_valid)

"""Value signals: a frame's risk statistic over valid pixels, a trajectory's over frames.

Statistics are tiny frozen (hashable, hence static) objects with one pure method, so a
sampler can vmap them and a config can hold them:

- frame statistics map ``(risk[N], valid[N])`` to a scalar (default: 75th percentile);
- trajectory reducers map ``(frame_values[t], frame_valid[t])`` to a scalar.

A frame with no valid pixel, and a trajectory with no valid frame, get ``EMPTY_RISK``
(1.0, maximally risky: a planner never prefers what it cannot see) and are flagged invalid;
no NaN is ever produced.
"""

from dataclasses import dataclass
from typing import Protocol

import jax
import jax.numpy as jnp

EMPTY_RISK = 1.0


def _order_key(x: jax.Array) -> jax.Array:
    """uint32 keys with the order of the float32 values (radix-sort trick; NaN excluded)."""
    bits = jax.lax.bitcast_convert_type(x.astype(jnp.float32), jnp.uint32)
    negative = (bits >> 31) == 1
    return jnp.where(negative, ~bits, bits | jnp.uint32(0x80000000))


def _from_key(key: jax.Array) -> jax.Array:
    negative = (key >> 31) == 0
    bits = jnp.where(negative, ~key, key & jnp.uint32(0x7FFFFFFF))
    return jax.lax.bitcast_convert_type(bits, jnp.float32)


def _select(keys: jax.Array, valid: jax.Array, k: jax.Array) -> jax.Array:
    """Key of the k-th smallest (0-based) valid entry: bisection on the 32-bit key space."""

    def step(_, bounds):
        lo, hi = bounds
        mid = lo + (hi - lo) // 2
        enough = jnp.sum(valid & (keys <= mid)) > k
        return jnp.where(enough, lo, mid + 1), jnp.where(enough, mid, hi)

    lo, _ = jax.lax.fori_loop(0, 32, step, (jnp.uint32(0), jnp.uint32(0xFFFFFFFF)))
    return lo


def masked_quantile(x: jax.Array, valid: jax.Array, q: float) -> jax.Array:
    """``numpy.quantile(x[valid], q)`` (linear interpolation) for 1-D ``x``; EMPTY_RISK if none.

    Exact order statistics by selection (33 counting passes) rather than a full sort,
    which on CPU is several times slower for image-sized inputs. The interpolation
    position q·(N − 1) is float32: exact in its integer part for N < 2²⁴ valid pixels,
    its fraction to ~N·2⁻²⁴ (NumPy uses float64).
    """
    count = jnp.sum(valid)
    pos = q * jnp.maximum(count - 1, 0).astype(jnp.float32)
    lo = jnp.floor(pos).astype(jnp.int32)
    frac = pos - lo
    keys = _order_key(x)
    key_lo = _select(keys, valid, lo)
    # the next order statistic: the same value again if it repeats, else the next larger
    repeats = jnp.sum(valid & (keys <= key_lo)) > lo + 1
    larger = jnp.min(jnp.where(valid & (keys > key_lo), keys, jnp.uint32(0xFFFFFFFF)))
    key_hi = jnp.where(repeats | (lo + 1 >= count), key_lo, larger)
    lo_v, hi_v = _from_key(key_lo), _from_key(key_hi)
    value = lo_v + frac * (hi_v - lo_v)
    return jnp.where(count > 0, value, EMPTY_RISK)


@dataclass(frozen=True)
class FrameQuantile:
    """Quantile q of the valid pixels' risk (the paper's value signal: q = 0.75)."""

    q: float = 0.75

    def __post_init__(self):
        if not 0.0 <= self.q <= 1.0:
            raise ValueError(f"FrameQuantile.q must be in [0, 1], got {self.q}")

    def __call__(self, r: jax.Array, valid: jax.Array) -> jax.Array:
        return masked_quantile(r, valid, self.q)


@dataclass(frozen=True)
class FrameMean:
    """Mean risk over valid pixels."""

    def __call__(self, r: jax.Array, valid: jax.Array) -> jax.Array:
        count = jnp.sum(valid)
        total = jnp.sum(jnp.where(valid, r, 0.0))
        return jnp.where(count > 0, total / jnp.maximum(count, 1), EMPTY_RISK)


@dataclass(frozen=True)
class FrameMax:
    """Largest risk over valid pixels."""

    def __call__(self, r: jax.Array, valid: jax.Array) -> jax.Array:
        return jnp.where(jnp.any(valid), jnp.max(jnp.where(valid, r, -jnp.inf)), EMPTY_RISK)


def _frame_mask(t: int, frames: tuple[int, ...] | None) -> jax.Array:
    if frames is None:
        return jnp.ones(t, bool)
    picked = sorted({f % t for f in frames if -t <= f < t})
    if not picked:
        raise ValueError(f"frame selection {frames} selects no frame of a {t}-frame trajectory")
    return jnp.zeros(t, bool).at[jnp.array(picked)].set(True)


@dataclass(frozen=True)
class TrajectoryMean:
    """Mean frame value over valid frames, optionally only over ``frames``.

    ``frames`` are indices into the trajectory (negative from the end, duplicates and
    out-of-range indices ignored); see :func:`first_last`.
    """

    frames: tuple[int, ...] | None = None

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
    """A frame statistic: ``(risk[N], valid[N]) -> []``; hashable (it is static config)."""

    def __call__(self, r: jax.Array, valid: jax.Array) -> jax.Array: ...


class TrajectoryStat(Protocol):
    """A trajectory reduction: ``(frame_values[t], frame_valid[t]) -> []``; hashable."""

    def __call__(self, values: jax.Array, valid: jax.Array) -> jax.Array: ...


def trajectory_values(
    frame_values: jax.Array, frame_valid: jax.Array, stat: TrajectoryStat
) -> jax.Array:
    """``stat`` applied over t for every (b, m): ``[b, t, m] -> [b, m]``."""
    per = jax.vmap(jax.vmap(stat, in_axes=(1, 1)), in_axes=(0, 0))
    return per(frame_values, frame_valid)

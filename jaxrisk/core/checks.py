"""Input validation: clear errors naming the argument, what was seen and what was expected.

Shape and dtype checks work on tracers as well as on arrays, so :func:`jaxrisk.score` runs
them while tracing and a user's ``jit``/``vmap``/``grad`` around it still gets them. Value
checks (finite, ranges) need the numbers, so they run on concrete inputs only (a traced
value cannot be read without a host round-trip). Invalid depth (≤ 0, NaN, inf) is data,
never an error.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np


class Shapes(NamedTuple):
    """Sizes of a frame batch: ``b t`` rollouts × frames, ``h w`` grid, ``H W`` depth, ``m``."""

    b: int
    t: int
    h: int
    w: int
    H: int
    W: int
    m: int


def concrete(x) -> bool:
    """Whether ``x`` holds numbers now (not a tracer, not None)."""
    return x is not None and not isinstance(x, jax.core.Tracer)


def shape(x) -> tuple[int, ...]:
    return tuple(np.shape(x))


def dtype(x):
    kind = getattr(x, "dtype", None)
    return np.asarray(x).dtype if kind is None else kind


def floating(name: str, x, ndim: int, dims: str) -> None:
    """``x`` must be a floating array of rank ``ndim``; ``dims`` names the expected axes."""
    if x is None:
        raise ValueError(f"{name} is required: expected a float array {dims}")
    if len(shape(x)) != ndim:
        raise ValueError(f"{name} must have shape {dims}, got shape {shape(x)}")
    if not jnp.issubdtype(dtype(x), jnp.floating):  # NumPy alone misses bfloat16
        raise TypeError(f"{name} must be a floating array {dims}, got dtype {dtype(x)}")


def grid(features, channels: int, featurize=None) -> tuple[int, int, int, int]:
    """``(b, t, h, w)`` of ``features[b, t, h, w, c]`` (or of ``featurize``'s grids)."""
    if featurize is None:
        floating("features", features, 5, "[b, t, h, w, c]")
        b, t, h, w, c = shape(features)
    else:
        if features is None or len(shape(features)) < 3:
            raise ValueError(f"frames must have shape [b, t, ...], got {shape(features)}")
        b, t = shape(features)[:2]
        frame = jax.ShapeDtypeStruct((1, *shape(features)[2:]), dtype(features))
        out = shape(jax.eval_shape(featurize, frame))
        if len(out) != 4:
            raise ValueError(f"featurize must return grids [F, h, w, c], got shape {out}")
        h, w, c = out[1:]
    if c != channels:
        raise ValueError(f"features has c = {c} channels, the likelihood model expects {channels}")
    if min(b, t, h, w) < 1:
        raise ValueError(f"empty input: features {shape(features)}")
    return b, t, h, w


def depth(depth_, b: int, t: int) -> tuple[int, int]:
    """``(H, W)`` of ``depth[b, t, H, W]``."""
    floating("depth", depth_, 4, "[b, t, H, W]")
    if shape(depth_)[:2] != (b, t):
        raise ValueError(
            f"features [b, t] = {(b, t)} and depth [b, t] = {shape(depth_)[:2]} must match"
        )
    if min(shape(depth_)) < 1:
        raise ValueError(f"empty input: depth {shape(depth_)}")
    return shape(depth_)[2:]


def held(features, category, channels: int) -> int:
    """``m`` of held objects ``features[m, c]``, ``category[m]`` (None: not checked)."""
    floating("held.features", features, 2, f"[m, {channels}]")
    m, c = shape(features)
    if m == 0:
        raise ValueError("no held object given (m = 0): pass at least one name or feature")
    if c != channels:
        raise ValueError(f"held.features has c = {c}, the likelihood model expects {channels}")
    if category is not None and shape(category) != (m,):
        raise ValueError(f"held.category must have shape [m] = ({m},), got {shape(category)}")
    if category is not None and not jnp.issubdtype(dtype(category), jnp.integer):
        raise TypeError(f"held.category must be integer category ids, got dtype {dtype(category)}")
    return m


def category_ids(name: str, ids, count: int) -> None:
    """Category ids must be −1 (unknown) or in ``[0, count)`` (concrete inputs only)."""
    if concrete(ids):
        ids = np.asarray(ids)
        bad = ids[(ids < -1) | (ids >= count)]
        if bad.size:
            raise ValueError(f"{name} must be −1 (unknown) or in [0, {count}), got {bad[0]}")


def unit_interval(name: str, x, slack: float = 1e-3) -> None:
    """Float colour must lie in [0, 1] (concrete inputs only): 0–255 floats are refused,
    never taken as saturated white."""
    if concrete(x):
        x = np.asarray(x, np.float32)
        lo, hi = float(np.min(x)), float(np.max(x))
        if lo < -slack or hi > 1 + slack:
            hint = " (0–255 values: pass uint8, or divide by 255)" if hi > 1.5 else ""
            raise ValueError(f"{name} floats must lie in [0, 1], got {lo:g}…{hi:g}{hint}")


def finite(name: str, x) -> None:
    """``x`` must hold no NaN or inf (concrete inputs only)."""
    if concrete(x) and not np.all(np.isfinite(np.asarray(x, np.float32))):
        raise ValueError(f"{name} must be finite, got NaN or inf")


def valid_mask(valid, depth_shape: tuple[int, ...]) -> None:
    if valid is None:
        return
    if shape(valid) != tuple(depth_shape):
        raise ValueError(
            f"valid must have the depth's shape {tuple(depth_shape)}, got {shape(valid)}"
        )
    if dtype(valid) != np.bool_:
        raise TypeError(f"valid must be a bool mask, got dtype {dtype(valid)}")


def intrinsics(k, b: int, t: int) -> None:
    """``(fx, fy, cx, cy)`` as ``[4]``, ``[b, 4]`` or ``[b, t, 4]``."""
    if k is None:
        raise ValueError("intrinsics (fx, fy, cx, cy) are required for the euclidean distance mode")
    kind = dtype(k)
    if not (jnp.issubdtype(kind, jnp.floating) or jnp.issubdtype(kind, jnp.integer)):
        raise TypeError(f"intrinsics must be numeric, got dtype {kind}")
    if shape(k) not in ((4,), (b, 4), (b, t, 4)):
        raise ValueError(
            f"intrinsics must have shape [4], [b, 4] or [b, t, 4] = {(b, t, 4)}, got {shape(k)}"
        )


def intrinsics_values(k) -> None:
    """Finite, fx, fy > 0 and cx, cy ≥ 0 (concrete inputs only; shapes: :func:`intrinsics`)."""
    if not concrete(k) or not shape(k) or shape(k)[-1] != 4:
        return
    rows = np.asarray(k, np.float64).reshape(-1, 4)
    finite = np.isfinite(rows).all(-1)
    if not finite.all():
        bad = tuple(float(x) for x in rows[~finite][0])
        raise ValueError(f"intrinsics must be finite, got (fx, fy, cx, cy) = {bad}")
    wrong = (rows[:, :2] <= 0).any(-1) | (rows[:, 2:] < 0).any(-1)
    if wrong.any():
        bad = tuple(float(x) for x in rows[wrong][0])
        raise ValueError(f"intrinsics need fx, fy > 0 and cx, cy ≥ 0, got (fx, fy, cx, cy) = {bad}")


def positions(pos, b: int, t: int, m: int) -> None:
    floating("held_position", pos, 4, f"[b, t, m, 3] = {(b, t, m, 3)}")
    if shape(pos) != (b, t, m, 3):
        raise ValueError(
            f"held_position must have shape [b, t, m, 3] = {(b, t, m, 3)}, got {shape(pos)}"
        )

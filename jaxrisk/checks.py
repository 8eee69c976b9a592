"""Input validation for the scorer: clear errors before any compilation.

Each check names the argument, the shape/dtype/value seen and what was expected.
Invalid depth (≤ 0, NaN, inf) is data, never an error.
"""

import jax.numpy as jnp
import numpy as np


def _shape(x) -> tuple[int, ...]:
    return tuple(np.shape(x))


def _dtype(x):
    return getattr(x, "dtype", np.asarray(x).dtype)


def floating(name: str, x, ndim: int | tuple[int, ...], dims: str):
    """``x`` must be a floating array of rank ``ndim``; ``dims`` names the expected axes."""
    ndims = (ndim,) if isinstance(ndim, int) else ndim
    if x is None:
        raise ValueError(f"{name} is required: expected a float array {dims}")
    if len(_shape(x)) not in ndims:
        raise ValueError(f"{name} must have shape {dims}, got shape {_shape(x)}")
    if not jnp.issubdtype(_dtype(x), jnp.floating):  # NumPy alone misses bfloat16
        raise TypeError(f"{name} must be a floating array {dims}, got dtype {_dtype(x)}")


def features_and_depth(features, depth, channels: int) -> tuple[int, int, int, int, int, int]:
    """Check ``features[b,t,h,w,c]`` and ``depth[b,t,H,W]``; return (b, t, h, w, H, W)."""
    floating("features", features, 5, "[b, t, h, w, c]")
    floating("depth", depth, 4, "[b, t, H, W]")
    b, t, h, w, c = _shape(features)
    if c != channels:
        raise ValueError(f"features has c = {c} channels, the likelihood model expects {channels}")
    if _shape(depth)[:2] != (b, t):
        raise ValueError(
            f"features [b, t] = {(b, t)} and depth [b, t] = {_shape(depth)[:2]} must match"
        )
    if min(b, t, h, w) < 1 or min(_shape(depth)) < 1:
        raise ValueError(f"empty input: features {_shape(features)}, depth {_shape(depth)}")
    return b, t, h, w, *_shape(depth)[2:]


def valid_mask(valid, depth_shape):
    if valid is None:
        return
    if _shape(valid) != tuple(depth_shape):
        raise ValueError(
            f"valid must have the depth's shape {tuple(depth_shape)}, got {_shape(valid)}"
        )
    if _dtype(valid) != np.bool_:
        raise TypeError(f"valid must be a bool mask, got dtype {_dtype(valid)}")


def intrinsics(k, b: int, t: int) -> np.ndarray:
    """``(fx, fy, cx, cy)`` as ``[4]``, ``[b, 4]`` or ``[b, t, 4]`` → float32 ``[b, t, 4]``."""
    if k is None:
        raise ValueError("intrinsics (fx, fy, cx, cy) are required for the euclidean distance mode")
    k = np.asarray(k)
    if not (np.issubdtype(k.dtype, np.floating) or np.issubdtype(k.dtype, np.integer)):
        raise TypeError(f"intrinsics must be numeric, got dtype {k.dtype}")
    if k.shape not in ((4,), (b, 4), (b, t, 4)):
        raise ValueError(
            f"intrinsics must have shape [4], [b, 4] or [b, t, 4] = {(b, t, 4)}, got {k.shape}"
        )
    k = k.astype(np.float32)
    rows = k.reshape(-1, 4)
    finite = np.isfinite(rows).all(-1)
    if not finite.all():
        bad = tuple(float(x) for x in rows[~finite][0])
        raise ValueError(f"intrinsics must be finite, got (fx, fy, cx, cy) = {bad}")
    wrong = (rows[:, :2] <= 0).any(-1) | (rows[:, 2:] < 0).any(-1)
    if wrong.any():
        bad = tuple(float(x) for x in rows[wrong][0])
        raise ValueError(f"intrinsics need fx, fy > 0 and cx, cy ≥ 0, got (fx, fy, cx, cy) = {bad}")
    if k.ndim == 1:
        k = np.broadcast_to(k, (b, t, 4))
    elif k.ndim == 2:
        k = np.broadcast_to(k[:, None], (b, t, 4))
    return k


def positions(pos, b: int, t: int, m: int):
    floating("held_position", pos, 4, f"[b, t, m, 3] = {(b, t, m, 3)}")
    if _shape(pos) != (b, t, m, 3):
        raise ValueError(
            f"held_position must have shape [b, t, m, 3] = {(b, t, m, 3)}, got {_shape(pos)}"
        )


def held(features, category, channels: int):
    floating("held.features", features, 2, f"[m, {channels}]")
    m, c = _shape(features)
    if m == 0:
        raise ValueError("no held object given (m = 0): pass at least one name or feature")
    if c != channels:
        raise ValueError(f"held.features has c = {c}, the likelihood model expects {channels}")
    if not np.all(np.isfinite(np.asarray(features))):
        raise ValueError("held.features must be finite, got NaN or inf")
    if _shape(category) != (m,):
        raise ValueError(f"held.category must have shape [m] = ({m},), got {_shape(category)}")

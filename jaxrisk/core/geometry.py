"""Unit vectors and the pinhole camera, for NumPy and JAX arrays alike.

One helper each, used everywhere (scorer, training pipeline, readers, synthetic world):
NumPy in → NumPy out in the input's precision (the training side works in float64),
JAX in → JAX out (traceable).

Camera conventions (OpenCV): pixel ``(u, v)`` is (column index, row index) and its centre
sits *at* ``(u, v)`` — not at ``(u + ½, v + ½)``; a point of depth ``z`` back-projects to
``X = (u − cx)·z / fx``, ``Y = (v − cy)·z / fy``, ``Z = z``; axes x right, y down, z forward.
"""

import jax
import jax.numpy as jnp
import numpy as np


def _xp(*arrays):
    return jnp if any(isinstance(a, jax.Array) for a in arrays) else np


def unit(x, axis: int = -1):
    """``x / ‖x‖`` along ``axis`` (a zero vector stays zero).

    A vector whose norm overflows (components near 1e38) or falls below 1e-12 (components
    near 1e-20) is first divided by its own largest magnitude: the direction of every
    finite non-zero vector comes out unit, whatever its scale, and depends on that vector
    alone. Other vectors get exactly ``x / ‖x‖``.
    """
    xp = _xp(x)
    x = x if xp is jnp else np.asarray(x)
    norm = xp.linalg.norm(x, axis=axis, keepdims=True)
    if not x.shape[axis]:
        return x
    plain = xp.isfinite(norm) & (norm >= 1e-12)

    def rescaled():
        peak = xp.max(xp.abs(x), axis=axis, keepdims=True)
        scaled = x / xp.where(peak > 0, peak, 1.0)
        small = xp.maximum(xp.linalg.norm(scaled, axis=axis, keepdims=True), 1e-12)
        return xp.where(plain, x / xp.where(plain, norm, 1.0), scaled / small)

    if xp is np:
        return rescaled()
    # the common case, every norm plain, reads x twice rather than five times
    return jax.lax.cond(jnp.all(plain), lambda: x / norm, rescaled)


def valid_depth(depth, mask=None):
    """Pixels with finite, positive depth (and ``mask`` true, when given)."""
    xp = _xp(depth, mask)
    ok = xp.isfinite(depth) & (depth > 0)
    return ok if mask is None else ok & mask


def back_project(depth, intrinsics):
    """Camera-frame points of a depth image.

    Args:
        depth: ``[..., H, W]`` metres (invalid pixels give meaningless points: mask them).
        intrinsics: ``[..., 4]`` = (fx, fy, cx, cy) in pixels of this ``H × W`` image,
            broadcastable against ``depth``'s leading axes.

    Returns:
        ``[..., H, W, 3]`` points (X right, Y down, Z forward), in ``depth``'s precision.
    """
    xp = _xp(depth, intrinsics)
    depth = depth if xp is jnp else np.asarray(depth)
    k = intrinsics if xp is jnp else np.asarray(intrinsics, depth.dtype)
    h, w = depth.shape[-2:]
    fx, fy, cx, cy = (k[..., i, None, None] for i in range(4))
    u = xp.arange(w, dtype=depth.dtype)[None, :]
    v = xp.arange(h, dtype=depth.dtype)[:, None]
    return xp.stack([(u - cx) * depth / fx, (v - cy) * depth / fy, depth], axis=-1)

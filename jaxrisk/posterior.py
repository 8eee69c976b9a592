"""Per-pixel distance and the posterior: viability v = g(d) · h'(d), risk r = 1 − v.

All functions here are written for one frame and one held object; the scorer vmaps them.
"""

import jax
import jax.numpy as jnp

from jaxrisk.bezier import viability_at

DISTANCE_MODES = ("euclidean", "depth")


def valid_depth(depth: jax.Array, mask: jax.Array | None = None) -> jax.Array:
    """Pixels with finite, positive depth (and ``mask`` true, when given)."""
    ok = jnp.isfinite(depth) & (depth > 0)
    return ok if mask is None else ok & mask


def pixel_distance(
    depth: jax.Array,
    intrinsics: jax.Array,
    position: jax.Array | None,
    mode: str = "euclidean",
) -> jax.Array:
    """Distance from each pixel's 3-D point to the held object.

    ``euclidean``: back-project pixel (u, v) with depth z to
    P = ((u − cx) z / fx, (v − cy) z / fy, z) and return ‖P − position‖.
    ``depth``: the camera rides on the held object, so d = z.

    Args:
        depth: ``[H, W]`` metres; invalid pixels may hold anything (mask them after).
        intrinsics: ``[4]`` = (fx, fy, cx, cy) in pixels of this ``H × W`` image.
        position: ``[3]`` held-object position in the camera frame (``euclidean`` only).
        mode: ``euclidean`` or ``depth``.

    Returns:
        ``[H, W]`` distances; non-finite where the depth or position is.
    """
    if mode == "depth":
        return depth
    if mode != "euclidean":
        raise ValueError(f"distance mode must be one of {DISTANCE_MODES}, got {mode!r}")
    fx, fy, cx, cy = intrinsics[0], intrinsics[1], intrinsics[2], intrinsics[3]
    h, w = depth.shape
    u = jnp.arange(w, dtype=jnp.float32)[None, :]
    v = jnp.arange(h, dtype=jnp.float32)[:, None]
    x = (u - cx) * depth / fx - position[0]
    y = (v - cy) * depth / fy - position[1]
    z = depth - position[2]
    return jnp.sqrt(x * x + y * y + z * z)


def viability(
    ctrl: jax.Array,
    h: jax.Array,
    distance: jax.Array,
    max_distance: float,
    modulation: str = "exp",
    lam: float = 0.5,
) -> jax.Array:
    """v = g(d; ctrl) · h'(d; h) per pixel (``ctrl[..., n]``, ``h[...]``, ``distance[...]``)."""
    return viability_at(ctrl, h, distance, max_distance, modulation, lam)


def risk(v: jax.Array) -> jax.Array:
    """r = 1 − v."""
    return 1.0 - v

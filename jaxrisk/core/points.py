"""Scene points of a risk map: depth frames → world points, pooled into cells or voxels.

:func:`world_points` back-projects every pixel and moves it to the world frame with its
camera-to-world pose; :func:`pool` merges the valid pixels sharing a segment id —
:func:`cell_segments` (feature cell under the pixel centre) or :func:`voxel_segments`
(world voxel) — into one point: the mean of their fields, weight = their count, ids of the
first pixel in raster order.
"""

import jax
import jax.numpy as jnp

from jaxrisk.core.geometry import back_project, valid_depth
from jaxrisk.core.prior import UNKNOWN, UNKNOWN_OBJECT
from jaxrisk.core.stages import nearest_index


def world_points(obs, t: int) -> tuple[jax.Array, jax.Array]:
    """World points ``[t, H, W, 3]`` of the depth and which are usable ``[t, H, W]``."""
    depth = jnp.asarray(obs.depth, jnp.float32)
    k = jnp.broadcast_to(jnp.asarray(obs.intrinsics, jnp.float32), (t, 4))
    ok = valid_depth(depth, obs.valid)
    camera = back_project(jnp.where(ok, depth, 1.0), k)
    if obs.poses is None:
        world = camera
    else:
        pose = jnp.asarray(obs.poses, jnp.float32)
        finite = jnp.all(jnp.isfinite(pose), axis=(1, 2))
        pose = jnp.where(finite[:, None, None], pose, jnp.eye(4))
        rot, shift = pose[:, None, None, :3, :3], pose[:, None, None, :3, 3]
        world = jnp.sum(rot * camera[..., None, :], axis=-1) + shift
        ok = ok & finite[:, None, None]
    ok = ok & jnp.all(jnp.isfinite(world), axis=-1)
    return jnp.where(ok[..., None], world, 0.0), ok


def cell_segments(t: int, h: int, w: int, height: int, width: int) -> jax.Array:
    """Segment id of each pixel ``[t·H·W]``: its frame's feature cell under the pixel centre."""
    rows = nearest_index(height, h)[:, None] * w
    cell = (rows + nearest_index(width, w)[None, :]).reshape(-1)  # [H*W]
    return (jnp.arange(t)[:, None] * (h * w) + cell[None, :]).reshape(-1)


def pool(px: dict, ok: jax.Array, segment: jax.Array, count: int) -> dict:
    """Valid pixels pooled by ``segment[N]`` into ``count`` points (weight = pixels)."""
    ones = ok.astype(jnp.float32)
    weight = jax.ops.segment_sum(ones, segment, count)
    safe = jnp.where(weight > 0, weight, 1.0)

    def mean(x):
        axes = [1] * (x.ndim - 1)
        total = jax.ops.segment_sum(x * ones.reshape(-1, *axes), segment, count)
        return total / safe.reshape(-1, *axes)

    size = ok.shape[0]
    first = jax.ops.segment_min(jnp.where(ok, jnp.arange(size), size), segment, count)
    first = jnp.clip(first, 0, size - 1)
    used = weight > 0
    extra = {"spread": jnp.where(used[:, None], mean(px["spread"]), 0.0)} if "spread" in px else {}
    return extra | dict(
        points=mean(px["points"]),
        ctrl=jnp.where(used[:, None, None], mean(px["ctrl"]), 0.5),
        prior=jnp.where(used[:, None], mean(px["prior"]), 0.5),
        reason=jnp.where(used[:, None], px["reason"][first], UNKNOWN_OBJECT),
        category=jnp.where(used, px["category"][first], UNKNOWN),
        weight=weight,
    )


def voxel_segments(points: jax.Array, ok: jax.Array, size: float) -> jax.Array:
    """Segment id of each pixel's voxel (ids 0.. in sorted voxel order; invalid pixels last)."""
    limit = 2**30
    cells = jnp.clip(jnp.floor(points / size), -limit, limit).astype(jnp.int32)
    cells = jnp.where(ok[:, None], cells, limit + 1)  # invalid pixels sort after every voxel
    order = jnp.arange(ok.shape[0])
    *keys, perm = jax.lax.sort((cells[:, 0], cells[:, 1], cells[:, 2], order), num_keys=3)
    step = (
        jnp.zeros(ok.shape[0], bool)
        .at[1:]
        .set(jnp.any(jnp.stack([k[1:] != k[:-1] for k in keys]), axis=0))
    )
    sorted_segment = jnp.cumsum(step)
    return jnp.zeros(ok.shape[0], jnp.int32).at[perm].set(sorted_segment.astype(jnp.int32))

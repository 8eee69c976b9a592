"""``build_risk_map``: check an observation on the host, build its map once (jitted), compact it.

The checked entry point beside the pure :func:`~jaxrisk.maps.riskmap.build_risk_map_unchecked`, as
:class:`~jaxrisk.Scorer` is beside :func:`~jaxrisk.score`: every input gets a clear error
(shapes always; values — finite features, intrinsics, rigid finite poses — because they
are concrete here), and the returned map holds only real points.
"""

import jax
import jax.numpy as jnp
import numpy as np

from jaxrisk.core import checks
from jaxrisk.core.bundle import ModelBundle
from jaxrisk.core.config import ScoreConfig
from jaxrisk.core.inputs import HeldObjects, check_held
from jaxrisk.maps.riskmap import Observation, PointSet, RiskMap, build_risk_map_unchecked, compact

_build = jax.jit(build_risk_map_unchecked)


def build_risk_map(
    bundle: ModelBundle,
    features,
    depth,
    held: HeldObjects,
    *,
    intrinsics,
    poses=None,
    valid=None,
    points: PointSet = PointSet(),
    config: ScoreConfig = ScoreConfig(),
) -> RiskMap:
    """The risk map of a static scene for ``m`` held objects, without its empty slots.

    Args:
        bundle: likelihood + LUTs.
        features: ``[t, h, w, c]`` feature grids of the observation's frames (``[h, w, c]``
            for one frame).
        depth: ``[t, H, W]`` (or ``[H, W]``) metres; ≤ 0, NaN or inf is an invalid pixel.
        held: :class:`HeldObjects` (:func:`jaxrisk.held_objects`).
        intrinsics: (fx, fy, cx, cy) of the depth image, ``[4]`` or ``[t, 4]``.
        poses: optional camera-to-world ``[t, 4, 4]`` (``[4, 4]`` for one frame); None:
            positions are given in the (first) camera's frame.
        valid: optional ``[t, H, W]`` bool mask.
        points: :class:`PointSet` (default: one point per feature cell).
        config: scoring options; the map answers queries with its statistics.

    Raises:
        ValueError, TypeError: bad shapes or values, named; an observation without a single
            valid pixel (an empty map).
    """
    if not isinstance(bundle, ModelBundle):
        raise TypeError(f"bundle must be a jaxrisk.ModelBundle, got {type(bundle).__name__}")
    if not isinstance(points, PointSet):
        raise TypeError(f"points must be a jaxrisk.PointSet, got {points!r}")
    check_held(held)
    single = checks.shape(features) and len(checks.shape(features)) == 3
    if single:
        features = jnp.asarray(features)[None]
        depth = None if depth is None else jnp.asarray(depth)[None]
        poses = None if poses is None else jnp.asarray(poses)[None]
        valid = None if valid is None else jnp.asarray(valid)[None]
    if isinstance(intrinsics, list | tuple):
        intrinsics = np.asarray(intrinsics, np.float32)
    checks.finite("features", features)
    checks.finite("held.features", held.features)
    checks.category_ids("held.category", held.category, len(bundle.categories))
    checks.intrinsics_values(intrinsics)
    if poses is not None:
        rigid_poses(poses)
    observation = Observation(features, depth, intrinsics, poses, valid)
    return compact(
        _build(
            bundle.program_key(),
            observation,
            HeldObjects(held.features, held.category),
            config,
            points,
        )
    )


def rigid_poses(poses) -> None:
    """Camera-to-world poses must be finite rigid transforms (concrete inputs only).

    Raises:
        ValueError: naming the first bad frame: NaN or inf, a last row other than
            (0, 0, 0, 1), or a rotation block that is not orthonormal with determinant +1.
    """
    if not checks.concrete(poses):
        return
    p = np.asarray(poses, np.float64)
    if p.ndim != 3 or p.shape[1:] != (4, 4):
        raise ValueError(f"poses must have shape [t, 4, 4], got shape {p.shape}")
    for i, pose in enumerate(p):
        if not np.all(np.isfinite(pose)):
            raise ValueError(f"poses[{i}] must be finite, got NaN or inf")
        if not np.allclose(pose[3], [0, 0, 0, 1], atol=1e-6):
            raise ValueError(f"poses[{i}] must end in the row (0, 0, 0, 1), got {pose[3]}")
        rot = pose[:3, :3]
        if not np.allclose(rot @ rot.T, np.eye(3), atol=1e-3) or np.linalg.det(rot) < 0:
            raise ValueError(
                f"poses[{i}] must be a rigid camera-to-world transform: its 3 × 3 block "
                "is not a rotation"
            )

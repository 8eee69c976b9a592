"""The scene risk map: everything of a static scene but the held object's position.

A frame's risk at pixel p is r_p(x) = 1 − g_p(d_p(x)) · h'_p(d_p(x)) with d_p(x) = ‖x − X_p‖:
only d depends on where the held object is. :func:`build_risk_map_unchecked` runs the scoring stages
(:func:`~jaxrisk.core.stages.frame_fields`: network, prior, grid → pixel) **once** per
observation and keeps, per scene point, its world position X_p, control values and prior;
a query (:mod:`jaxrisk.maps.query`) then costs distances, Bernstein sums and a
statistic. Point sets (:class:`PointSet`):

- ``pixels``: every pixel of every frame; invalid ones stay as points of weight 0, so the
  shape is static. One frame, identity pose: values equal the scorer's exactly.
- ``cells``: the valid pixels under each feature cell (nearest cell, as ids are resized)
  pooled into one point: the mean of their world points, control values and priors.
- ``voxels``: the valid pixels in each world voxel of edge ``voxel_size`` pooled alike
  (frames of a multi-view observation merge where they overlap).

Each point's ``weight`` counts the pixels it stands for, so statistics stay pixel-weighted;
pooled control values stay increasing (a mean of increasing vectors is). Pooled ids are
those of the point's first pixel in raster order. :func:`compact` drops the weight-0
points on the host.
"""

from dataclasses import dataclass, field, replace
from typing import Literal

import jax
import jax.numpy as jnp
import numpy as np

from jaxrisk.core import checks
from jaxrisk.core import points as scene_points
from jaxrisk.core.bundle import ModelBundle
from jaxrisk.core.config import ScoreConfig
from jaxrisk.core.inputs import HeldObjects
from jaxrisk.core.modes import check_mode
from jaxrisk.core.score import sound_grids
from jaxrisk.core.stages import frame_fields, likelihood_weights, network_constants

PointKind = Literal["pixels", "cells", "voxels"]


@jax.tree_util.register_static
@dataclass(frozen=True)
class PointSet:
    """Which scene points a map keeps (static: a new point set is a new program):
    ``PointSet("pixels")``, ``PointSet("cells")``, ``PointSet("voxels", 0.01)``.

    Attributes:
        kind: ``pixels`` (exact), ``cells`` (one point per feature cell) or ``voxels``.
        voxel_size: voxel edge in metres (``voxels`` only).
    """

    kind: PointKind = "cells"
    voxel_size: float = 0.01

    def __post_init__(self):
        check_mode("PointSet.kind", self.kind, PointKind)
        if not (isinstance(self.voxel_size, int | float) and self.voxel_size > 0):
            raise ValueError(f"PointSet.voxel_size must be > 0 metres, got {self.voxel_size!r}")


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Observation:
    """One observation of a static scene: ``t`` frames (one or several views).

    Attributes:
        features: ``[t, h, w, c]`` feature grids (normalised inside).
        depth: ``[t, H, W]`` metres; ≤ 0, NaN or inf is an invalid pixel.
        intrinsics: (fx, fy, cx, cy) of the ``H × W`` depth: ``[4]`` or ``[t, 4]``.
        poses: optional ``[t, 4, 4]`` camera-to-world poses (world point = T · camera
            point); None: the camera frame is the world frame. A frame whose pose is not
            finite contributes no point.
        valid: optional ``[t, H, W]`` bool mask of usable pixels.
    """

    features: jax.Array
    depth: jax.Array
    intrinsics: jax.Array
    poses: jax.Array | None = None
    valid: jax.Array | None = None


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class RiskMap:
    """A scene's points and their risk fields for ``m`` held objects (a pytree).

    Attributes:
        points: ``[P, 3]`` world positions X_p, metres.
        ctrl: ``[m, P, n]`` likelihood control values.
        prior: ``[m, P]`` P(safe) h.
        reason: ``[m, P]`` int32 hazard-reason id (−1 none).
        category: ``[P]`` int32 scene category (−1 unknown).
        weight: ``[P]`` pixels each point stands for (0: not a point; ignored).
        max_distance: D of the likelihood model (static).
        config: the :class:`ScoreConfig` queries use: modulation, λ, frame and trajectory
            statistics, ``queries_per_chunk`` (static).
        corrupt: scalar bool, true when a frame of the observation held a non-finite
            feature: the map then knows nothing reliable about the scene, so every query
            is invalid with risk EMPTY_RISK (1), never a low risk. None: not known corrupt.
        spread: ``[m, P]`` with an ensemble (``ScoreConfig.risk`` ``mean``/``upper``): the
            members' std of the control values, averaged over the controls (pooled like
            ``ctrl``): where the likelihood is unsure. None with one network.
    """

    points: jax.Array
    ctrl: jax.Array
    prior: jax.Array
    reason: jax.Array
    category: jax.Array
    weight: jax.Array
    max_distance: float = field(metadata=dict(static=True))
    config: ScoreConfig = field(default=ScoreConfig(), metadata=dict(static=True))
    corrupt: jax.Array | None = None
    spread: jax.Array | None = None

    @property
    def size(self) -> int:
        """P, the number of points (weight-0 ones included)."""
        return int(self.points.shape[0])

    @property
    def m(self) -> int:
        return int(self.ctrl.shape[0])

    def with_config(self, config: ScoreConfig) -> "RiskMap":
        """The same map queried with another statistic, modulation or chunk size."""
        if not isinstance(config, ScoreConfig):
            raise TypeError(f"config must be a jaxrisk.ScoreConfig, got {type(config).__name__}")
        return replace(self, config=config)


def build_risk_map_unchecked(
    bundle: ModelBundle,
    observation: Observation,
    held: HeldObjects,
    config: ScoreConfig = ScoreConfig(),
    points: PointSet = PointSet(),
) -> RiskMap:
    """The :class:`RiskMap` of an observation: the network runs once, here. Pure, jittable.

    Args:
        bundle: likelihood + LUTs.
        observation: frames, depth, intrinsics and optional poses.
        held: the ``m`` held objects.
        config: scoring options (``distance`` must be ``euclidean``); the map keeps it for
            its queries.
        points: the point set.

    Returns:
        A map of static size: ``t·H·W`` points for ``pixels`` and ``voxels`` (unused ones of
        weight 0; :func:`compact` drops them), ``t·h·w`` for ``cells``.
    """
    if not isinstance(observation, Observation):
        raise TypeError(
            "observation must be a jaxrisk.maps.riskmap.Observation, "
            f"got {type(observation).__name__}"
        )
    if config.distance != "euclidean":
        raise ValueError(
            "a risk map needs ScoreConfig(distance='euclidean'): with 'depth' the risk does "
            "not depend on where the held object is"
        )
    t, h, w, height, width = _observation_shapes(bundle, observation, held)
    model = bundle.model
    weights = likelihood_weights(bundle, config)
    curves = network_constants(bundle, held, config, weights)
    grids, corrupt, usable = sound_grids(observation.features, height, width)
    # a map keeps one estimate: no second (images-only) estimate is computed for it
    fields = frame_fields(
        bundle, held, grids, height, width, replace(config, outputs="values"), weights, curves
    )
    world, ok = scene_points.world_points(observation, t)  # [t, H, W, 3], [t, H, W]
    ok = ok & usable  # pixels of dead (zero-norm) cells are no points
    m, n = held.features.shape[0], fields.ctrl.shape[-1]
    px = dict(
        points=world.reshape(-1, 3),
        ctrl=fields.ctrl.reshape(-1, m, n),
        prior=fields.prior.reshape(-1, m),
        reason=fields.reason.reshape(-1, m),
        category=fields.category.reshape(-1),
    )
    if fields.spread is not None:
        px["spread"] = fields.spread.reshape(-1, m)
    ok = ok.reshape(-1)
    if points.kind == "pixels":
        pooled = px | dict(weight=ok.astype(jnp.float32))
    elif points.kind == "cells":
        segment = scene_points.cell_segments(t, h, w, height, width)
        pooled = scene_points.pool(px, ok, segment, t * h * w)
    else:
        segment = scene_points.voxel_segments(px["points"], ok, points.voxel_size)
        pooled = scene_points.pool(px, ok, segment, ok.size)
    return RiskMap(
        points=pooled["points"],
        ctrl=jnp.moveaxis(pooled["ctrl"], 1, 0),
        prior=pooled["prior"].T,
        reason=pooled["reason"].T.astype(jnp.int32),
        category=pooled["category"].astype(jnp.int32),
        weight=pooled["weight"],
        max_distance=float(model.cfg.max_distance),
        config=config,
        corrupt=jnp.any(corrupt),
        spread=None if fields.spread is None else pooled["spread"].T,
    )


def _observation_shapes(
    bundle, obs: Observation, held: HeldObjects
) -> tuple[int, int, int, int, int]:
    """Shape and dtype checks (trace-safe): ``(t, h, w, H, W)``."""
    checks.floating("observation.features", obs.features, 4, "[t, h, w, c]")
    t, h, w, c = checks.shape(obs.features)
    if c != bundle.config.features:
        raise ValueError(
            f"observation.features has c = {c} channels, the model expects {bundle.config.features}"
        )
    checks.floating("observation.depth", obs.depth, 3, "[t, H, W]")
    if checks.shape(obs.depth)[0] != t:
        raise ValueError(
            f"observation.features has t = {t} frames but depth has {checks.shape(obs.depth)[0]}"
        )
    if min(t, h, w, *checks.shape(obs.depth)) < 1:
        raise ValueError(f"empty observation: features {checks.shape(obs.features)}")
    height, width = checks.shape(obs.depth)[1:]
    if obs.intrinsics is None:
        raise ValueError("observation.intrinsics (fx, fy, cx, cy) of the depth image are required")
    kind = checks.dtype(obs.intrinsics)
    if not jnp.issubdtype(kind, jnp.number):
        raise TypeError(
            f"observation.intrinsics must be numeric (fx, fy, cx, cy), got {type(obs.intrinsics)}"
        )
    if checks.shape(obs.intrinsics) not in ((4,), (t, 4)):
        raise ValueError(
            f"observation.intrinsics must have shape [4] or [t, 4] = {(t, 4)}, "
            f"got {checks.shape(obs.intrinsics)}"
        )
    if obs.poses is not None:
        checks.floating("observation.poses", obs.poses, 3, f"[t, 4, 4] = {(t, 4, 4)}")
        if checks.shape(obs.poses) != (t, 4, 4):
            raise ValueError(
                f"observation.poses must have shape [t, 4, 4] = {(t, 4, 4)}, "
                f"got {checks.shape(obs.poses)}"
            )
    checks.valid_mask(obs.valid, (t, height, width))
    checks.held(held.features, held.category, c)
    checks.category_ids("held.category", held.category, len(bundle.categories))
    return t, h, w, height, width


def compact(rmap: RiskMap) -> RiskMap:
    """The map without its weight-0 points (host side: the size depends on the data).

    Raises:
        ValueError: the map has no point at all (no valid depth in the observation).
    """
    keep = np.flatnonzero(np.asarray(rmap.weight) > 0)
    if keep.size == 0:
        raise ValueError(
            "the risk map is empty: no pixel of the observation has valid depth and a finite pose"
        )
    return replace(
        rmap,
        points=rmap.points[keep],
        ctrl=rmap.ctrl[:, keep],
        prior=rmap.prior[:, keep],
        reason=rmap.reason[:, keep],
        category=rmap.category[keep],
        weight=rmap.weight[keep],
        spread=None if rmap.spread is None else rmap.spread[:, keep],
    )

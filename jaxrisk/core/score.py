"""``score``: ``b`` rollouts × ``t`` frames × ``m`` held objects, one pure function.

Per chunk of frames (``ScoreConfig.frames_per_chunk`` at a time, whatever ``b·t`` is):
feature grids → :func:`~jaxrisk.core.stages.frame_fields` (planes) → per frame and held object
:func:`~jaxrisk.core.posterior.posterior` → frame statistic; then the trajectory
reduction and the ranking over rollouts (:mod:`jaxrisk.core.values`).

``score`` has no side effects and no host round-trips: put it inside your own
``jax.jit`` (the config is a static pytree; ``featurize``, when used, a static argument),
``jax.vmap`` it over a batch of
rollouts, or ``jax.grad`` through it with respect to held positions (with a
differentiable frame statistic such as :class:`~jaxrisk.FrameMean`).

**Cell-level scoring**, ``ScoreConfig(resolution="cells")``: each feature cell one point.

For world-model rollouts — ``b × t`` imagined frames that all differ, so no risk map can
be shared — the per-pixel stage at full resolution is most of a frame's cost. Here each
feature cell is one scene point at the mean camera-frame position of its valid pixels
(those whose centre falls in the cell, as ids are resized), weighted by their count,
with the cell's own control values and prior (no upsampling); the frame value is the
weighted statistic over the cells, as for a risk map's ``cells`` point set. With
``distance="depth"`` the point's distance is its pixels' mean depth. Values only.

Everything else is the scorer's: corrupt frames (a non-finite feature) are invalid at
EMPTY_RISK, a non-finite held position makes its frame invalid, and the gradient with
respect to held positions flows through the distances.
"""

import dataclasses
import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp

from jaxrisk.core import checks
from jaxrisk.core.bezier import bezier_cdf
from jaxrisk.core.bundle import ModelBundle
from jaxrisk.core.chunking import chunked
from jaxrisk.core.config import ScoreConfig
from jaxrisk.core.geometry import valid_depth
from jaxrisk.core.inputs import FrameBatch
from jaxrisk.core.points import cell_segments
from jaxrisk.core.posterior import attenuated_prior, point_distance, posterior, risk, viability
from jaxrisk.core.results import RiskImages, ScoreResult
from jaxrisk.core.search import SearchIndex, search_index
from jaxrisk.core.stages import (
    Fields,
    bilinear_planes,
    frame_fields,
    grid_cells,
    likelihood_weights,
    network_constants,
)
from jaxrisk.core.values import EMPTY_RISK, ranking, trajectory_values


def cell_points(depth, intrinsics, valid, h: int, w: int, distance: str):
    """The cells' points ``[h·w, 3]`` (mean of their valid pixels; camera frame) and weights
    ``[h·w]`` (valid pixels per cell) of one frame's depth ``[H, W]``.

    The back-projection is summed per coordinate plane (Σ z, Σ (u − cx)·z / fx, …): the
    same means as back-projecting every pixel, without an ``[H, W, 3]`` array."""
    height, width = depth.shape
    ok = valid_depth(depth, valid)
    z = jnp.where(ok, depth, 0.0)
    weight = _cell_sums(ok.astype(jnp.float32), h, w).reshape(h * w)
    safe = jnp.where(weight > 0, weight, 1.0)
    mean_z = _cell_sums(z, h, w).reshape(h * w) / safe
    if distance == "euclidean":
        fx, fy, cx, cy = (intrinsics[i] for i in range(4))
        u = jnp.arange(width, dtype=z.dtype)[None, :] - cx
        v = jnp.arange(height, dtype=z.dtype)[:, None] - cy
        mean_x = _cell_sums(u * z, h, w).reshape(h * w) / (fx * safe)
        mean_y = _cell_sums(v * z, h, w).reshape(h * w) / (fy * safe)
    else:  # the distance is the depth: a point at (0, 0, z), the held object at the origin
        mean_x = mean_y = jnp.zeros_like(mean_z)
    return jnp.stack([mean_x, mean_y, mean_z], axis=-1), weight


def _cell_sums(x: jax.Array, h: int, w: int) -> jax.Array:
    """Sums over each cell's pixels of ``x [H, W, ...]`` → ``[h, w, ...]``: a reshape where
    the cells tile the image exactly (the same pixels, far faster), else by segment."""
    height, width = x.shape[:2]
    rest = x.shape[2:]
    if height % h == 0 and width % w == 0:
        tiles = x.reshape(h, height // h, w, width // w, *rest)
        return jnp.sum(tiles, axis=(1, 3))
    segment = cell_segments(1, h, w, height, width)
    return jax.ops.segment_sum(x.reshape(height * width, *rest), segment, h * w).reshape(
        h, w, *rest
    )


def cell_frame(fields: Fields, depth, intrinsics, position, valid, *, max_distance, config):
    """One frame: cell fields (``ctrl [h, w, m, n]``, ``prior [h, w, m]``) → per held object
    its value and validity ``[m]``."""
    h, w, m, n = fields.ctrl.shape
    points, weight = cell_points(depth, intrinsics, valid, h, w, config.distance)
    ctrl, prior = fields.ctrl.reshape(h * w, m, n), fields.prior.reshape(h * w, m)

    def held(ctrl, prior, x):  # [P, n], [P], [3]
        finite = jnp.all(jnp.isfinite(x))
        d = point_distance(points, jnp.where(finite, x, 0.0))
        g = bezier_cdf(ctrl, d, max_distance)
        r = risk(viability(g, attenuated_prior(prior, d, config.modulation, config.lam)))
        counted = (weight > 0) & jnp.isfinite(r) & finite
        value = config.frame_stat(jnp.where(counted, r, EMPTY_RISK), counted, weight)
        return dict(value=value, valid=jnp.any(counted))

    return jax.vmap(held, in_axes=(1, 1, 0))(ctrl, prior, position)


# a cell whose largest |component| is below this carries no direction (padding, or values
# at the edge of float32's normal range): its pixels are invalid. Absolute and per cell, so
# that no other cell's scale can make a cell dead.
DEAD_CELL = 1e-30


def score(
    bundle: ModelBundle,
    batch: FrameBatch,
    config: ScoreConfig = ScoreConfig(),
    *,
    featurize: Callable[[jax.Array], jax.Array] | None = None,
    curves: jax.Array | None = None,
    index: SearchIndex | None = None,
    fields: Fields | None = None,
) -> ScoreResult:
    """Score a batch: frame values ``[b, t, m]``, trajectory values and ranking ``[b, m]``.

    Args:
        bundle: likelihood + LUTs (a pytree).
        batch: the frames, depth, camera and held objects (a pytree).
        config: static options (see :class:`ScoreConfig`).
        featurize: optional pure function from a chunk of ``batch.features`` ``[F, ...]``
            (e.g. raw RGB) to feature grids ``[F, h, w, c]``, run inside the frame loop so
            features exist for one chunk of frames at a time.
        curves: with ``likelihood="centroids"``, the centroid curves of these held
            objects if already computed (:func:`~jaxrisk.core.stages.network_constants`:
            the network once per (held object, centroid) pair, which a caller scoring the
            same held objects again need not repeat); None: computed here.
        index: with ``search="shortlist"``, the centroids' principal directions if
            already computed (:func:`~jaxrisk.core.search.search_index`, a function of the
            bundle alone); None: computed here, once per call.
        fields: with ``resolution="cells"``, the batch's cell fields if already computed
            (:func:`~jaxrisk.core.stages.grid_cells` of its frames' sound grids,
            :func:`sound_grids`, ``[b·t, h, w]`` frames first — a caller that reads the
            same fields for something else need not search twice); None: computed here.

    Returns:
        A :class:`ScoreResult` (with :class:`RiskImages` when ``outputs="images"``).

    Raises:
        ValueError, TypeError: shapes or dtypes that do not fit (checked while tracing).
    """
    shapes = _shapes(bundle, batch, config, featurize)
    if fields is not None:
        _check_given_fields(fields, shapes, config, featurize)
    model = bundle.model
    weights = likelihood_weights(bundle, config)  # once per program
    searched = fields is None
    if searched and (curves is None or config.likelihood != "centroids"):
        curves = network_constants(bundle, batch.held, config, weights)
    if searched and config.search == "shortlist" and index is None:
        index = search_index(bundle.object_lut, config.search_dims)
    cells = config.resolution == "cells"
    one = cell_frame if cells else _one_frame
    frame = functools.partial(one, max_distance=model.cfg.max_distance, config=config)

    def chunk(x):  # F frames: grids → scene fields → posterior and value per frame
        grids = x["features"] if featurize is None else featurize(x["features"])
        grids, corrupt, usable = sound_grids(grids, shapes.H, shapes.W)
        if x["fields"] is not None:  # the caller's, of these very frames
            got = x["fields"]
        elif cells:  # each cell one point (jaxrisk.core.score)
            got = grid_cells(bundle, batch.held, grids, config, weights, curves, index)
        else:
            got = frame_fields(
                *(bundle, batch.held, grids, shapes.H, shapes.W, config, weights, curves),
                planes=True,
                index=index,
            )
        valid = usable if x["valid"] is None else usable & x["valid"]
        out = jax.vmap(frame)(got, x["depth"], x["k"], x["pos"], valid)
        return _mark_corrupt(out, corrupt)

    frames = dict(_frames(batch, config, shapes), fields=fields)
    out = chunked(chunk, frames, config.frames_per_chunk)
    return _result(out, shapes, config)


def sound_grids(grids: jax.Array, height: int, width: int):
    """The non-finite and degenerate feature policy, per chunk of grids ``[F, h, w, c]``.

    Returns ``(grids, corrupt [F], usable [F, H, W])``: a frame holding any non-finite
    feature is **corrupt** (scored invalid with risk ``EMPTY_RISK`` = 1, and counted so in
    its trajectory: corruption never makes a rollout look safer). Everything else is decided
    **per cell**, so that one cell never changes the risk outside its own bilinear footprint:
    a cell whose largest magnitude is below ``DEAD_CELL`` (1e-30: a zero padding cell, say)
    carries no direction and is an invalid cell — every pixel whose interpolation touches one
    is unusable; any other finite cell is a direction, whatever its scale (1e-20 or 1e38:
    the unit vectors downstream are computed per vector, without overflow or underflow).
    Values are multiplied by ¼ (exact in float32's normal range) so that interpolating two
    cells near float32's largest value cannot round to inf. Dead cells and cells holding a
    non-finite entry are replaced by a fixed unit vector so that nothing downstream sees a
    NaN, in values or gradients.
    """
    grids = grids.astype(jnp.float32)
    # finiteness by one sum per cell (x·0 is 0 exactly where x is finite): no [F, h, w, c]
    # mask, and XLA can fuse it with the largest magnitude below
    finite = jnp.sum(grids * 0.0, -1) == 0.0  # [F, h, w]
    corrupt = ~jnp.all(finite, axis=tuple(range(1, finite.ndim)))
    # a cell holding a non-finite entry is replaced whole (its frame is corrupt: scored
    # EMPTY_RISK whatever its cells say)
    alive = finite & (jnp.max(jnp.abs(grids), -1) >= DEAD_CELL)
    filler = jnp.zeros(grids.shape[-1], grids.dtype).at[0].set(1)
    grids = jnp.where(alive[..., None], grids * 0.25, filler)
    # every cell alive (the common case): every pixel usable, without upsampling
    usable = jax.lax.cond(
        jnp.all(alive),
        lambda: jnp.ones((grids.shape[0], height, width), bool),
        lambda: bilinear_planes(alive, height, width) > 1.0 - 1e-4,  # [F, H, W]
    )
    return grids, corrupt, usable


def _mark_corrupt(out: dict, corrupt: jax.Array) -> dict:
    """Corrupt frames: value ``EMPTY_RISK``, not valid, flagged (``corrupt [F, m]``)."""
    bad = corrupt[:, None]
    out = dict(out, value=jnp.where(bad, EMPTY_RISK, out["value"]), valid=out["valid"] & ~bad)
    out["corrupt"] = jnp.broadcast_to(bad, out["valid"].shape)
    if "risk" in out:
        px = bad[..., None, None]
        out.update(risk=jnp.where(px, EMPTY_RISK, out["risk"]), valid_px=out["valid_px"] & ~px)
        if "other_risk" in out:
            out.update(other_risk=jnp.where(px, EMPTY_RISK, out["other_risk"]))
    return out


def _frames(batch: FrameBatch, config: ScoreConfig, s: checks.Shapes) -> dict:
    """The batch as ``b·t`` frames (the loop's leading axis), with camera and positions."""
    n = s.b * s.t
    if config.distance == "euclidean":
        k = jnp.broadcast_to(_per_frame(batch.intrinsics), (s.b, s.t, 4))
        pos = batch.held_position
    else:
        k, pos = jnp.ones((s.b, s.t, 4)), jnp.zeros((s.b, s.t, s.m, 3))
    return dict(
        # [b*t, h, w, c] grids, or raw frames [b*t, ...] that ``featurize`` turns into them
        features=batch.features.reshape(n, *batch.features.shape[2:]),
        depth=batch.depth.reshape(n, s.H, s.W).astype(jnp.float32),
        k=k.reshape(n, 4).astype(jnp.float32),
        pos=pos.reshape(n, s.m, 3).astype(jnp.float32),
        valid=None if batch.valid is None else batch.valid.reshape(n, s.H, s.W),
    )


def _per_frame(k) -> jax.Array:
    """Intrinsics ``[4]``, ``[b, 4]`` or ``[b, t, 4]`` → broadcastable to ``[b, t, 4]``."""
    k = jnp.asarray(k)
    return k[:, None] if k.ndim == 2 else k


def _one_frame(fields: Fields, depth, k, pos, valid, *, max_distance, config) -> dict:
    """One frame: planes (``ctrl [m, n, H, W]``, ``prior [m, H, W]``) → per held object its
    value (and images)."""
    held = functools.partial(_one_held_object, max_distance=max_distance, config=config)
    out = jax.vmap(held, in_axes=(0, 0, None, None, 0, None))(
        fields.ctrl, fields.prior, depth, k, pos, valid
    )
    if config.outputs == "images":
        out.update(reason=fields.reason, category=fields.category)
        if fields.spread is not None:
            out.update(spread=fields.spread)
        if fields.other is not None:  # the ensemble's other estimate: its risk image only
            image = functools.partial(_risk_image, max_distance=max_distance, config=config)
            out.update(
                other_risk=jax.vmap(image, in_axes=(0, 0, None, None, 0, None))(
                    fields.other, fields.prior, depth, k, pos, valid
                )
            )
    return out


def _held_posterior(ctrl, prior, depth, k, position, valid, *, max_distance, config):
    """One frame, one held object: the posterior, and which pixels count."""
    post = posterior(
        ctrl,
        prior,
        depth,
        k,
        position,
        valid,
        max_distance=max_distance,
        distance=config.distance,
        modulation=config.modulation,
        lam=config.lam,
        ctrl_axis=0,
    )
    return post, post.valid & jnp.isfinite(post.risk)  # a non-finite risk is never a value


def _risk_image(*args, max_distance, config) -> jax.Array:
    """One frame, one held object: the risk image alone (EMPTY_RISK where not counted)."""
    post, counted = _held_posterior(*args, max_distance=max_distance, config=config)
    return jnp.where(counted, post.risk, EMPTY_RISK)


def _one_held_object(ctrl, prior, depth, k, position, valid, *, max_distance, config) -> dict:
    """One frame, one held object: the posterior and its frame statistic."""
    post, counted = _held_posterior(
        ctrl, prior, depth, k, position, valid, max_distance=max_distance, config=config
    )
    out = dict(
        value=config.frame_stat(post.risk.reshape(-1), counted.reshape(-1)),
        valid=jnp.any(counted),
    )
    if config.outputs == "images":
        out.update(
            risk=jnp.where(counted, post.risk, EMPTY_RISK),
            viability=jnp.where(post.valid, post.viability, 0.0),
            likelihood=jnp.where(post.valid, post.likelihood, 0.0),
            prior=prior,
            valid_px=counted,
        )
    return out


def _result(out: dict, s: checks.Shapes, config: ScoreConfig) -> ScoreResult:
    """Per-frame loop outputs → values, trajectory values, ranking (and images)."""
    frame_values = out["value"].reshape(s.b, s.t, s.m)
    frame_valid = out["valid"].reshape(s.b, s.t, s.m)
    corrupt = out["corrupt"].reshape(s.b, s.t, s.m)
    # corrupt frames count, at EMPTY_RISK: a corrupted rollout never ranks safer
    traj = trajectory_values(frame_values, frame_valid | corrupt, config.trajectory_stat)
    result = ScoreResult(
        frame_values, frame_valid, traj, jnp.any(frame_valid, 1), ranking(traj), None, corrupt
    )
    if config.outputs != "images":
        return result
    px = lambda x: x.reshape(s.b, s.t, s.m, s.H, s.W)  # noqa: E731
    images = RiskImages(
        risk=px(out["risk"]),
        viability=px(out["viability"]),
        likelihood=px(out["likelihood"]),
        prior=px(out["prior"]),
        reason=px(out["reason"]).astype(jnp.int32),
        category=out["category"].reshape(s.b, s.t, s.H, s.W).astype(jnp.int32),
        valid=px(out["valid_px"]),
        spread=px(out["spread"]) if "spread" in out else None,
    )
    if "other_risk" in out:  # an ensemble: both estimates' risk images
        pair = (images.risk, px(out["other_risk"]))
        mean, upper = pair if config.risk == "mean" else pair[::-1]
        images = dataclasses.replace(images, risk_mean=mean, risk_upper=upper)
    return dataclasses.replace(result, images=images)


def _check_given_fields(fields, s: checks.Shapes, config: ScoreConfig, featurize) -> None:
    """``score(fields=)``: cell fields ``[b·t, h, w, m, …]`` of the batch's own cells."""
    if config.resolution != "cells":
        raise ValueError(
            f"score(fields=) passes cell fields: it needs ScoreConfig(resolution='cells'), "
            f"got resolution={config.resolution!r}"
        )
    if featurize is not None:
        raise ValueError("score(fields=) and featurize= exclude each other: fields are features'")
    if not isinstance(fields, Fields):
        raise TypeError(f"fields must be jaxrisk.core.stages.Fields, got {type(fields).__name__}")
    want = (s.b * s.t, s.h, s.w, s.m)
    if tuple(fields.ctrl.shape[:4]) != want or tuple(fields.prior.shape) != want:
        raise ValueError(
            f"fields must hold every frame's cells [b·t, h, w, m] = {want} (ctrl [..., n], "
            f"prior), got ctrl {tuple(fields.ctrl.shape)} and prior {tuple(fields.prior.shape)}"
        )


def _shapes(bundle, batch, config, featurize) -> checks.Shapes:
    """Every shape and dtype check, at trace time; values are checked by the wrappers."""
    if not isinstance(batch, FrameBatch):
        raise TypeError(f"batch must be a jaxrisk.FrameBatch, got {type(batch).__name__}")
    c = bundle.config.features
    b, t, h, w = checks.grid(batch.features, c, featurize)
    height, width = checks.depth(batch.depth, b, t)
    m = checks.held(batch.held.features, batch.held.category, c)
    checks.category_ids("held.category", batch.held.category, len(bundle.categories))
    checks.valid_mask(batch.valid, (b, t, height, width))
    if config.distance == "euclidean":
        checks.intrinsics(batch.intrinsics, b, t)
        checks.positions(batch.held_position, b, t, m)
    return checks.Shapes(b, t, h, w, height, width, m)

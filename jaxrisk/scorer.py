"""The scorer: ``b`` videos × ``t`` frames × ``m`` held objects in one compiled call.

Pipeline per frame (DESIGN §3), vmapped over held objects and streamed over frames in
fixed-size chunks:

1. likelihood control values and prior on the feature grid (``resolution="grid"``), or on
   bilinearly upsampled, re-normalised features at every pixel (``"pixel"``, the
   original's way: ~(H·W)/(h·w) times more network work);
2. grid → pixel: control values and prior bilinearly, category/reason ids nearest-cell;
3. per pixel: distance, Bézier CDF, attenuated prior, viability, risk;
4. frame value over valid pixels, trajectory value over frames, ranking over rollouts.

Bilinear upsampling of control values is exact for curves (a convex combination of
increasing control vectors is increasing) but not for the network: it interpolates the
network's outputs rather than evaluating the network on interpolated features. The
benchmark measures that difference against ``resolution="pixel"``.
"""

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx

from jaxrisk import checks, resize
from jaxrisk.bezier import attenuated_prior, bezier_cdf
from jaxrisk.bundle import ModelBundle
from jaxrisk.chunking import chunked
from jaxrisk.posterior import DISTANCE_MODES, pixel_distance, valid_depth
from jaxrisk.prior import UNKNOWN, ObjectLUT, PriorConfig, RiskLUT, category_index, classify, prior
from jaxrisk.results import HeldObjects, RiskImages, ScoreResult
from jaxrisk.values import (
    EMPTY_RISK,
    FrameQuantile,
    FrameStat,
    TrajectoryMean,
    TrajectoryStat,
    ranking,
    trajectory_values,
)


@dataclass(frozen=True)
class ScoreConfig:
    """Everything that shapes the compiled scoring program (all static).

    Attributes:
        distance: ``euclidean`` (paper; needs intrinsics and held positions) or ``depth``
            (camera on the held object, d = z; the original code).
        modulation: ``exp`` (paper, 1 − e^{−λd}(1 − h)) or ``gauss`` (original code).
        lam: λ of ``exp`` in 1/m.
        prior: category assignment (top-1 / soft top-5, temperature, τ).
        frame_stat: risk statistic of a frame over valid pixels.
        trajectory_stat: reduction of frame values over a trajectory.
        resolution: ``grid`` (network on the feature grid, then upsampled) or ``pixel``.
        outputs: ``values`` (planners: no images materialised) or ``images``.
        frames_per_chunk: frames processed together; memory is bounded by this, not t.
        pairs_per_chunk: (held, cell) pairs per network call inside a chunk.
        matmul_dtype: ``float32`` or ``bfloat16`` (faster, approximate) network matmuls.
    """

    distance: str = "euclidean"
    modulation: str = "exp"
    lam: float = 0.5
    prior: PriorConfig = PriorConfig()
    frame_stat: FrameStat = FrameQuantile(0.75)
    trajectory_stat: TrajectoryStat = TrajectoryMean()
    resolution: str = "grid"
    outputs: str = "values"
    frames_per_chunk: int = 1
    pairs_per_chunk: int = 2048
    matmul_dtype: str = "float32"

    def __post_init__(self):
        choices = {
            "distance": DISTANCE_MODES,
            "modulation": ("exp", "gauss"),
            "resolution": ("grid", "pixel"),
            "outputs": ("values", "images"),
            "matmul_dtype": ("float32", "bfloat16"),
        }
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise ValueError(
                    f"ScoreConfig.{name} must be one of {allowed}, got {getattr(self, name)!r}"
                )
        for name in ("frames_per_chunk", "pairs_per_chunk"):
            if getattr(self, name) < 1:
                raise ValueError(f"ScoreConfig.{name} must be ≥ 1, got {getattr(self, name)}")
        if not self.lam > 0:
            raise ValueError(f"ScoreConfig.lam must be > 0, got {self.lam}")


def _unit(x):
    return x / jnp.maximum(jnp.linalg.norm(x, axis=-1, keepdims=True), 1e-12)


class Scorer:
    """Scores feature batches with one jitted program per input shape.

    The network is ``nnx.split`` once here; each call runs a plain ``jax.jit`` function
    that merges it inside, so repeated calls pay no graph traversal and equal shapes never
    retrace (``trace_count`` counts traces).

    Example::

        scorer = Scorer(bundle, ScoreConfig(distance="depth"))
        held = scorer.held(names=["solo cup"])
        result = scorer(features, depth, held)        # features [b,t,h,w,c], depth [b,t,H,W]
        result.trajectory_values, result.ranking      # [b, m], [b, m]
    """

    def __init__(self, bundle: ModelBundle, config: ScoreConfig = ScoreConfig()):
        self.bundle = bundle
        self.config = config
        self.trace_count = 0
        self._graphdef, self._params = nnx.split(bundle.model, nnx.Param)
        self._luts = (bundle.object_lut, bundle.risk_lut)
        self._score = jax.jit(self._score_impl, static_argnames=("shape",))

    def held(
        self, names: list[str] | None = None, features: np.ndarray | None = None
    ) -> HeldObjects:
        """Held objects by category name, by feature ``[m, c]``, or both (name sets category).

        A name alone uses the unit mean of that category's LUT centroids as its feature;
        a feature alone is classified with the object LUT (unknown → category −1, h = 0.5).
        Unknown names raise a ValueError listing close matches.
        """
        lut = self.bundle.object_lut
        if names is None and features is None:
            raise ValueError("held objects need names, features, or both")
        if isinstance(names, str):
            names = [names]
        cats = None
        if names is not None:
            cats = np.array([category_index(lut.names, n) for n in names], np.int32)
        if features is None:
            features = (
                np.stack([lut.category_feature(c) for c in cats])
                if len(cats)
                else np.zeros((0, lut.features), np.float32)
            )
        features = np.asarray(features)
        checks.held(features, np.zeros(features.shape[:1]), self.bundle.config.features)
        feats = _unit(jnp.asarray(features, jnp.float32))
        if cats is None:
            cats = np.asarray(classify(feats, lut, self.config.prior)[0], np.int32)
        elif len(cats) != len(feats):
            raise ValueError(f"got {len(cats)} held names but {len(feats)} held features")
        labels = (
            tuple(names)
            if names is not None
            else tuple(lut.names[c] if c >= 0 else "unknown" for c in cats)
        )
        return HeldObjects(feats, jnp.asarray(cats, jnp.int32), labels)

    def __call__(
        self,
        features,
        depth,
        held: HeldObjects | list[str],
        *,
        intrinsics=None,
        held_position=None,
        valid=None,
    ) -> ScoreResult:
        """Score a batch.

        Args:
            features: ``[b, t, h, w, c]`` float feature grids (normalised here).
            depth: ``[b, t, H, W]`` float depth in metres; ≤ 0, NaN or inf is invalid.
            held: :class:`HeldObjects` (see :meth:`held`) or a list of category names.
            intrinsics: (fx, fy, cx, cy) of the ``H × W`` depth image, ``[4]``, ``[b, 4]`` or
                ``[b, t, 4]`` (``euclidean`` mode only).
            held_position: ``[b, t, m, 3]`` held-object positions in the camera frame,
                metres (``euclidean`` only); non-finite rows make that frame invalid.
            valid: optional ``[b, t, H, W]`` bool mask of usable pixels.

        Returns:
            A :class:`ScoreResult`.
        """
        b, t, h, w, hh, ww = checks.features_and_depth(features, depth, self.bundle.config.features)
        held, k, pos, mask = self.frame_inputs(
            held, (b, t, hh, ww), intrinsics, held_position, valid
        )
        return self._score(
            self._params,
            self._luts,
            held,
            jnp.asarray(features, jnp.float32),
            jnp.asarray(depth, jnp.float32),
            k,
            pos,
            mask,
            shape=(b, t, h, w, hh, ww),
        )

    def frame_inputs(self, held, depth_shape, intrinsics, held_position, valid) -> tuple:
        """Validate the non-feature inputs of a call; return them as the program takes them.

        Returns:
            ``((features [m, c], category [m]), k [b, t, 4], pos [b, t, m, 3], mask)``.
        """
        if not isinstance(held, HeldObjects):
            held = self.held(names=held)
        b, t, hh, ww = depth_shape
        checks.held(held.features, held.category, self.bundle.config.features)
        checks.valid_mask(valid, (b, t, hh, ww))
        m = held.m
        if self.config.distance == "euclidean":
            k = checks.intrinsics(intrinsics, b, t)
            checks.positions(held_position, b, t, m)
            pos = jnp.asarray(held_position, jnp.float32)
        else:
            k = np.ones((b, t, 4), np.float32)
            pos = jnp.zeros((b, t, m, 3), jnp.float32)
        mask = None if valid is None else jnp.asarray(valid)
        return (held.features, held.category), jnp.asarray(k), pos, mask

    def program(self):
        """The unjitted scoring function, for composing into a larger jitted program.

        ``program()(params, luts, held, features, depth, k, pos, mask, shape=...)`` with
        ``params, luts = scorer.arrays`` and the rest from :meth:`frame_inputs`. With
        ``featurize=f``, ``features`` are raw frames ``[b, t, ...]`` and ``f`` maps a chunk of
        them ``[F, ...]`` to grids ``[F, h, w, c]`` inside the frame loop, so features exist
        for ``frames_per_chunk`` frames at a time only (``shape`` names that grid's h, w).
        """
        return self._score_impl

    @property
    def arrays(self) -> tuple:
        """``(likelihood params, (object LUT, risk LUT))``: the program's array inputs."""
        return self._params, self._luts

    # --- the compiled program -------------------------------------------------------

    def _score_impl(
        self, params, luts, held, features, depth, k, pos, mask, *, shape, featurize=None
    ):
        self.trace_count += 1  # runs only while tracing
        cfg = self.config
        b, t, h, w, hh, ww = shape
        n = b * t
        model = nnx.merge(self._graphdef, params)
        object_lut, risk_lut = luts
        held_features, held_category = held
        m = held_features.shape[0]
        dtype = jnp.bfloat16 if cfg.matmul_dtype == "bfloat16" else jnp.float32
        folded = model.folded_projection()
        frames = dict(
            # [b*t, h, w, c], or raw frames [b*t, ...] that ``featurize`` turns into them
            features=features.reshape(n, *features.shape[2:]),
            depth=depth.reshape(n, hh, ww),
            k=k.reshape(n, 4),
            pos=pos.reshape(n, m, 3),
            mask=None if mask is None else mask.reshape(n, hh, ww),
        )

        def cells_fn(cells):
            """Likelihood + prior of unit features ``cells[B, c]`` for every held object."""
            ctrl = model.cross(held_features, cells, dtype=dtype, folded=folded)  # [m, B, n]
            category, nearest = classify(cells, object_lut, cfg.prior)
            h_, reason = jax.vmap(lambda c: prior(c, category, nearest, risk_lut))(held_category)
            return dict(ctrl=jnp.moveaxis(ctrl, 0, 1), h=h_.T, reason=reason.T, category=category)

        def grid_fields(feats):
            """[F, h, w, c] → per-pixel fields [F, H, W, ...] via the grid."""
            f_ = feats.shape[0]
            cells = _unit(feats.reshape(-1, feats.shape[-1]))  # [F*h*w, c]
            out = chunked(cells_fn, cells, cfg.pairs_per_chunk)
            out = jax.tree_util.tree_map(lambda x: x.reshape(f_, h, w, *x.shape[1:]), out)
            up = jax.vmap(lambda x: resize.bilinear(x, hh, ww))
            near = jax.vmap(lambda x: resize.nearest(x, hh, ww))
            return dict(
                ctrl=up(out["ctrl"]),
                h=up(out["h"]),
                reason=near(out["reason"]),
                category=near(out["category"]),
            )

        def pixel_fields(feats):
            """[F, h, w, c] → per-pixel fields by running network and prior at every pixel."""
            f_ = feats.shape[0]
            idx = jnp.arange(f_ * hh * ww)
            fi, rem = jnp.divmod(idx, hh * ww)
            rows, cols = jnp.divmod(rem, ww)

            def at_pixels(ids):
                fi_, r_, c_ = ids
                sample = jax.vmap(
                    lambda i, r, c: resize.bilinear_at(feats[i], r[None], c[None], hh, ww)[0]
                )
                return cells_fn(_unit(sample(fi_, r_, c_)))

            out = chunked(at_pixels, (fi, rows, cols), cfg.pairs_per_chunk)
            return jax.tree_util.tree_map(lambda x: x.reshape(f_, hh, ww, *x.shape[1:]), out)

        fields_fn = grid_fields if cfg.resolution == "grid" else pixel_fields
        images = cfg.outputs == "images"
        max_distance = model.cfg.max_distance

        def pixel_stage(ctrl, h_, depth_, k_, pos_, mask_):
            """One frame, one held object: ``ctrl[H, W, n]``, ``h_[H, W]`` → value and images."""
            d = pixel_distance(depth_, k_, pos_, cfg.distance)
            ok = valid_depth(depth_, mask_) & jnp.isfinite(d)
            d = jnp.where(ok, d, 0.0)
            g = bezier_cdf(ctrl, d, max_distance)
            v = g * attenuated_prior(h_, d, cfg.modulation, cfg.lam)
            r = 1.0 - v
            value = cfg.frame_stat(r.reshape(-1), ok.reshape(-1))
            out = dict(value=value, valid=jnp.any(ok))
            if images:
                out.update(
                    risk=jnp.where(ok, r, EMPTY_RISK),
                    viability=jnp.where(ok, v, 0.0),
                    likelihood=g,
                    prior=h_,
                    valid_px=ok,
                )
            return out

        def frame_chunk(x):
            feats = x["features"] if featurize is None else featurize(x["features"])
            fields = fields_fn(feats)

            def one_frame(fl, depth_, k_, pos_, mask_):
                # fields are [H, W, m, ...]; vmap the pixel stage over m.
                per_m = jax.vmap(pixel_stage, in_axes=(2, 2, None, None, 0, None))
                out = per_m(fl["ctrl"], fl["h"], depth_, k_, pos_, mask_)
                if images:
                    out["reason"] = jnp.moveaxis(fl["reason"], 2, 0)
                    out["category"] = fl["category"]
                return out

            return jax.vmap(one_frame)(fields, x["depth"], x["k"], x["pos"], x["mask"])

        out = chunked(frame_chunk, frames, cfg.frames_per_chunk)
        frame_values = out["value"].reshape(b, t, m)
        frame_valid = out["valid"].reshape(b, t, m)
        traj = trajectory_values(frame_values, frame_valid, cfg.trajectory_stat)
        traj_valid = jnp.any(frame_valid, axis=1)
        imgs = None
        if images:
            px = lambda x: x.reshape(b, t, m, hh, ww)  # noqa: E731
            imgs = RiskImages(
                risk=px(out["risk"]),
                viability=px(out["viability"]),
                likelihood=px(out["likelihood"]),
                prior=px(out["prior"]),
                reason=px(out["reason"]).astype(jnp.int32),
                category=out["category"].reshape(b, t, hh, ww).astype(jnp.int32),
                valid=px(out["valid_px"]),
            )
        return ScoreResult(frame_values, frame_valid, traj, traj_valid, ranking(traj), imgs)


__all__ = [
    "HeldObjects",
    "ObjectLUT",
    "RiskImages",
    "RiskLUT",
    "ScoreConfig",
    "ScoreResult",
    "Scorer",
    "UNKNOWN",
]

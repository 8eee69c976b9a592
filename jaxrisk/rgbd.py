"""RGB-D frames → risk values in one compiled program: DINOv3 backbone + the scorer.

``RGBDScorer(backbone, bundle)(rgb, depth, held, ...)`` preprocesses ``rgb[b, t, H, W, 3]``
(resize keeping aspect to a patch multiple, ImageNet normalisation), runs the backbone
(optionally with the shift trick) and feeds the unit feature grids straight into the
scorer — all inside one ``jax.jit``. The backbone runs inside the scorer's fixed-size frame
loop (``ScoreConfig.frames_per_chunk`` frames, ``DenseConfig.images_per_chunk`` images per
backbone call), so neither activations nor feature grids grow with ``b·t``. Held objects come from
reference images and masks through the same backbone (:meth:`RGBDScorer.held`).
"""

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx

from jaxrisk.backbone.dense import DenseConfig, dense_features, fine_factor
from jaxrisk.backbone.model import DINOv3
from jaxrisk.backbone.preprocess import preprocess, target_size
from jaxrisk.bundle import ModelBundle
from jaxrisk.scorer import HeldObjects, ScoreConfig, Scorer, ScoreResult


def _rgb_shape(rgb, ndim: int, dims: str) -> tuple[int, ...]:
    shape = tuple(np.shape(rgb))
    if len(shape) != ndim or shape[-1] != 3:
        raise ValueError(f"rgb must have shape {dims}, got shape {shape}")
    dtype = getattr(rgb, "dtype", np.asarray(rgb).dtype)
    if not (dtype == np.uint8 or jnp.issubdtype(dtype, jnp.floating)):
        raise TypeError(f"rgb must be uint8 (0–255) or float in [0, 1], got dtype {dtype}")
    if min(shape) < 1:
        raise ValueError(f"empty rgb input, shape {shape}")
    if dtype != np.uint8 and not np.isfinite(np.asarray(rgb, np.float32)).all():
        raise ValueError("rgb must be finite (got NaN or inf): colour has no invalid value")
    return shape


def _area_weights(cells: int, pixels: int) -> np.ndarray:
    """``[cells, pixels]``: the share of cell i's extent ``[i·P/n, (i+1)·P/n)`` in pixel j."""
    edges = np.arange(cells + 1) * pixels / cells
    lo = np.maximum(edges[:-1, None], np.arange(pixels)[None, :])
    hi = np.minimum(edges[1:, None], np.arange(pixels)[None, :] + 1.0)
    return np.clip(hi - lo, 0.0, None) * cells / pixels


class RGBDScorer:
    """Scores RGB-D batches with a DINOv3 backbone and a model bundle.

    Example::

        backbone = DINOv3.from_pretrained("facebook/dinov3-vitl16-pretrain-lvd1689m")
        rgbd = RGBDScorer(backbone, load_bundle("bundle/"), ScoreConfig(distance="depth"))
        held = rgbd.held(reference_rgb, reference_mask, names=["solo cup"])   # [m, H, W, ...]
        result = rgbd(rgb, depth, held)     # rgb [b, t, H, W, 3] uint8, depth [b, t, H, W] m
        result.frame_values, result.ranking
    """

    def __init__(
        self,
        backbone: DINOv3,
        bundle: ModelBundle,
        config: ScoreConfig | None = None,
        dense: DenseConfig | None = None,
    ):
        """
        Args:
            backbone: the DINOv3 giving the features the bundle's likelihood was trained on;
                split once here, so set its ``matmul_dtype`` before constructing.
            bundle: likelihood + LUTs; its feature width must be the backbone's.
            config: scoring options (default ``ScoreConfig()``).
            dense: image size and shift-trick options (default ``DenseConfig()``).
        """
        config = config or ScoreConfig()
        dense = dense or DenseConfig()
        c = backbone.config.hidden_size
        if c != bundle.config.features:
            raise ValueError(
                f"the backbone gives c = {c} features but the likelihood model expects "
                f"{bundle.config.features}: use a bundle trained on this backbone's features"
            )
        fine_factor(backbone.config.patch_size, dense.stride)  # a bad stride fails here
        self.backbone = backbone
        self.dense = dense
        self.scorer = Scorer(bundle, config)
        self.trace_count = 0
        self._graphdef, self._backbone_params = nnx.split(backbone)
        self._score = jax.jit(self._score_impl, static_argnames=("shape",))
        self._features = jax.jit(self._features_impl, static_argnames=("size",))

    # --- features ----------------------------------------------------------------------

    def input_size(self, height: int, width: int) -> tuple[int, int]:
        """Network input size ``(H', W')`` for ``height × width`` frames."""
        return target_size(height, width, self.backbone.config.patch_size, self.dense.target_height)

    def grid_shape(self, height: int, width: int) -> tuple[int, int]:
        """Feature grid ``(h, w)`` for ``height × width`` frames (finer with the shift trick)."""
        hh, ww = self.input_size(height, width)
        ph, pw = self.backbone.config.patch_size
        k = fine_factor((ph, pw), self.dense.stride)
        return hh // ph * k, ww // pw * k

    def _frames_to_grids(self, params, frames, size):
        """``frames[N, H, W, 3]`` raw → unit grids ``[N, h, w, c]`` (traced)."""
        model = nnx.merge(self._graphdef, params)
        return dense_features(
            model.patch_features,
            frames,
            self.backbone.config.patch_size,
            self.dense.stride,
            self.dense.images_per_chunk,
            prepare=lambda x: preprocess(x, size),
        )

    def _features_impl(self, params, frames, *, size):
        self.trace_count += 1
        return self._frames_to_grids(params, frames, size)

    def features(self, rgb) -> jax.Array:
        """Unit feature grids ``[b, t, h, w, c]`` of ``rgb[b, t, H, W, 3]``."""
        b, t, height, width, _ = _rgb_shape(rgb, 5, "[b, t, H, W, 3]")
        frames = jnp.asarray(rgb).reshape(b * t, height, width, 3)
        out = self._features(self._backbone_params, frames, size=self.input_size(height, width))
        return out.reshape(b, t, *out.shape[1:])

    def held(self, rgb, mask, names: list[str] | None = None) -> HeldObjects:
        """Held objects from reference images: the unit mean feature over each mask.

        Args:
            rgb: ``[m, H, W, 3]`` reference images (uint8 or float in [0, 1]).
            mask: ``[m, H, W]`` bool, the held object's pixels in each image.
            names: optional category names (else the object LUT classifies the features).

        Each grid cell is weighted by the fraction of its area the mask covers.
        """
        m, height, width, _ = _rgb_shape(rgb, 4, "[m, H, W, 3]")
        mask = np.asarray(mask)
        if mask.shape != (m, height, width):
            raise ValueError(
                f"mask must have the reference images' shape [m, H, W] = {(m, height, width)}, "
                f"got {mask.shape}"
            )
        empty = [i for i in range(m) if not mask[i].astype(bool).any()]
        if empty:
            raise ValueError(f"held-object masks {empty} are empty: each needs ≥ 1 pixel")
        grids = self._features(
            self._backbone_params, jnp.asarray(rgb), size=self.input_size(height, width)
        )  # [m, h, w, c]
        h, w = grids.shape[1:3]
        cover = np.einsum(  # [m, h, w] fraction of each cell's area inside the mask
            "yY,mYX,xX->myx",
            _area_weights(h, height),
            mask.astype(np.float64),
            _area_weights(w, width),
        )
        mean = jnp.einsum("mhw,mhwc->mc", jnp.asarray(cover, jnp.float32), grids)
        mean = mean / jnp.asarray(cover.sum((1, 2))[:, None], jnp.float32)
        return self.scorer.held(names=names, features=np.asarray(mean))

    # --- scoring -----------------------------------------------------------------------

    def __call__(
        self,
        rgb,
        depth,
        held: HeldObjects | list[str],
        *,
        intrinsics=None,
        held_position=None,
        valid=None,
    ) -> ScoreResult:
        """Score RGB-D rollouts.

        Args:
            rgb: ``[b, t, H, W, 3]`` uint8 (or float in [0, 1]) colour frames.
            depth: ``[b, t, Hd, Wd]`` float metres (any resolution; usually registered to rgb);
                ≤ 0, NaN or inf is invalid.
            held, intrinsics, held_position, valid: as :meth:`jaxrisk.Scorer.__call__`
                (intrinsics are those of the depth image).

        Returns:
            A :class:`jaxrisk.ScoreResult`.
        """
        b, t, height, width, _ = _rgb_shape(rgb, 5, "[b, t, H, W, 3]")
        depth_shape = tuple(np.shape(depth))
        if len(depth_shape) != 4 or depth_shape[:2] != (b, t):
            raise ValueError(
                f"depth must have shape [b, t, H, W] with rgb's [b, t] = {(b, t)}, "
                f"got {depth_shape}"
            )
        if not jnp.issubdtype(getattr(depth, "dtype", np.asarray(depth).dtype), jnp.floating):
            raise TypeError(f"depth must be float metres, got dtype {np.asarray(depth).dtype}")
        held, k, pos, mask = self.scorer.frame_inputs(
            held, depth_shape, intrinsics, held_position, valid
        )
        params, luts = self.scorer.arrays
        return self._score(
            self._backbone_params,
            params,
            luts,
            held,
            jnp.asarray(rgb),
            jnp.asarray(depth, jnp.float32),
            k,
            pos,
            mask,
            shape=(b, t, height, width, *depth_shape[2:]),
        )

    def _score_impl(self, backbone_params, params, luts, held, rgb, depth, k, pos, mask, *, shape):
        self.trace_count += 1  # runs only while tracing
        b, t, height, width, hd, wd = shape
        size = self.input_size(height, width)
        h, w = self.grid_shape(height, width)
        # the backbone runs inside the scorer's frame loop: features exist for one chunk of
        # frames (ScoreConfig.frames_per_chunk) at a time, whatever b·t is
        featurize = lambda frames: self._frames_to_grids(backbone_params, frames, size)  # noqa: E731
        return self.scorer.program()(
            params,
            luts,
            held,
            rgb,
            depth,
            k,
            pos,
            mask,
            shape=(b, t, h, w, hd, wd),
            featurize=featurize,
        )

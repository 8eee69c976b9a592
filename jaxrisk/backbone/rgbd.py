"""RGB-D frames → risk values in one compiled program: DINOv3 backbone + the scorer.

:func:`score_rgbd` is :func:`jaxrisk.score` with the backbone as its ``featurize``: it
preprocesses ``rgb[b, t, H, W, 3]`` (resize keeping aspect to a patch multiple, ImageNet
normalisation), runs the backbone (optionally with the shift trick) and feeds the unit
feature grids into the scorer's stages — inside the scorer's fixed-size frame loop
(``ScoreConfig.frames_per_chunk`` frames, ``DenseConfig.images_per_chunk`` images per
backbone call), so neither activations nor feature grids grow with ``b·t``.
:class:`RGBDScorer` checks inputs and jits it; held objects come from reference images
and masks through the same backbone (:meth:`RGBDScorer.reference_features`).
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxrisk.backbone.dense import DenseConfig, dense_features, fine_factor
from jaxrisk.backbone.model import DINOv3
from jaxrisk.backbone.preprocess import preprocess, target_size
from jaxrisk.core import checks
from jaxrisk.core.bundle import ModelBundle
from jaxrisk.core.config import ScoreConfig
from jaxrisk.core.inputs import FrameBatch, HeldObjects
from jaxrisk.core.nn import Network, cast_kernels
from jaxrisk.core.results import ScoreResult
from jaxrisk.core.score import score
from jaxrisk.core.scorer import Scorer


def rgb_features(
    backbone: Network, frames: jax.Array, dense: DenseConfig, size: tuple[int, int]
) -> jax.Array:
    """Unit feature grids ``[N, h, w, c]`` of raw ``frames[N, H, W, 3]`` (network input size)."""
    model = backbone.module()
    return dense_features(
        functools.partial(model.patch_features, matmul_dtype=dense.matmul_dtype or "float32"),
        frames,
        model.config.patch_size,
        dense.stride,
        dense.images_per_chunk,
        prepare=lambda x: preprocess(x, size),
    )


def score_rgbd(
    backbone: Network,
    bundle: ModelBundle,
    batch: FrameBatch,
    config: ScoreConfig = ScoreConfig(),
    dense: DenseConfig = DenseConfig(),
) -> ScoreResult:
    """:func:`jaxrisk.score` of a batch whose ``features`` are RGB frames ``[b, t, H, W, 3]``.

    Pure like ``score``: jit it with ``config`` and ``dense`` static.
    """
    _rgb_shape(batch.features, 5, "[b, t, H, W, 3]")
    dense = dense.following(config.matmul_dtype)
    patch = backbone.module().config.patch_size
    size = target_size(*batch.features.shape[2:4], patch, dense.target_height)
    featurize = functools.partial(rgb_features, backbone, dense=dense, size=size)
    return score(bundle, batch, config, featurize=featurize)


def _rgb_shape(rgb, ndim: int, dims: str) -> tuple[int, ...]:
    shape = checks.shape(rgb)
    if len(shape) != ndim or shape[-1] != 3:
        raise ValueError(f"rgb must have shape {dims}, got shape {shape}")
    dtype = checks.dtype(rgb)
    if not (dtype == np.uint8 or jnp.issubdtype(dtype, jnp.floating)):
        raise TypeError(f"rgb must be uint8 (0–255) or float in [0, 1], got dtype {dtype}")
    if min(shape) < 1:
        raise ValueError(f"empty rgb input, shape {shape}")
    if dtype != np.uint8:
        checks.finite("rgb", rgb)  # colour has no invalid value
        checks.unit_interval("rgb", rgb)
    return shape


def _area_weights(cells: int, pixels: int) -> np.ndarray:
    """``[cells, pixels]``: the share of cell i's extent ``[i·P/n, (i+1)·P/n)`` in pixel j."""
    edges = np.arange(cells + 1) * pixels / cells
    lo = np.maximum(edges[:-1, None], np.arange(pixels)[None, :])
    hi = np.minimum(edges[1:, None], np.arange(pixels)[None, :] + 1.0)
    return np.clip(hi - lo, 0.0, None) * cells / pixels


_SCORE_RGBD = jax.jit(score_rgbd, static_argnames=("config", "dense"))
_FEATURES = jax.jit(rgb_features, static_argnames=("dense", "size"))


class RGBDScorer:
    """Scores RGB-D batches with a DINOv3 backbone and a model bundle.

    Example::

        backbone = DINOv3.from_pretrained("facebook/dinov3-vitl16-pretrain-lvd1689m")
        bundle = load_bundle("bundle/")
        rgbd = RGBDScorer(backbone, bundle, ScoreConfig(distance="depth"))
        feats = rgbd.reference_features(reference_rgb, reference_mask)  # [m, H, W, ...]
        held = held_objects(bundle, names=["solo cup"], features=feats)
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
            backbone: the DINOv3 giving the features the bundle's likelihood was trained on
                (split once here).
            bundle: likelihood + LUTs; its feature width must be the backbone's.
            config: scoring options (default ``ScoreConfig()``).
            dense: image size, shift trick and backbone matmul dtype (default ``DenseConfig()``:
                the backbone's matmuls in ``config.matmul_dtype``, as the likelihood's).
        """
        config = config or ScoreConfig()
        dense = (dense or DenseConfig()).following(config.matmul_dtype)
        c = backbone.config.hidden_size
        if c != bundle.config.features:
            raise ValueError(
                f"the backbone gives c = {c} features but the likelihood model expects "
                f"{bundle.config.features}: use a bundle trained on this backbone's features"
            )
        fine_factor(backbone.config.patch_size, dense.stride)  # a bad stride fails here
        self.backbone = Network.of(backbone)
        if dense.matmul_dtype != "float32":  # kernels cast once, not in every call
            self.backbone = cast_kernels(self.backbone, dense.matmul_dtype)
        self.backbone_config = backbone.config
        self.dense = dense
        self.scorer = Scorer(bundle, config)
        # one compiled program per (config, dense, shapes), shared by every RGBDScorer
        self._score = functools.partial(_SCORE_RGBD, config=config, dense=dense)
        self._features = functools.partial(_FEATURES, dense=dense)

    def input_size(self, height: int, width: int) -> tuple[int, int]:
        """Network input size ``(H', W')`` for ``height × width`` frames."""
        return target_size(height, width, self.backbone_config.patch_size, self.dense.target_height)

    def grid_shape(self, height: int, width: int) -> tuple[int, int]:
        """Feature grid ``(h, w)`` for ``height × width`` frames (finer with the shift trick)."""
        hh, ww = self.input_size(height, width)
        ph, pw = self.backbone_config.patch_size
        k = fine_factor((ph, pw), self.dense.stride)
        return hh // ph * k, ww // pw * k

    def features(self, rgb) -> jax.Array:
        """Unit feature grids ``[b, t, h, w, c]`` of ``rgb[b, t, H, W, 3]``."""
        b, t, height, width, _ = _rgb_shape(rgb, 5, "[b, t, H, W, 3]")
        frames = jnp.asarray(rgb).reshape(b * t, height, width, 3)
        out = self._features(self.backbone, frames, size=self.input_size(height, width))
        return out.reshape(b, t, *out.shape[1:])

    def reference_features(self, rgb, mask) -> jax.Array:
        """Held objects' features ``[m, c]`` from reference images: the mean feature over
        each mask, for :func:`jaxrisk.held_objects` (with category names, or classified by
        the object LUT without).

        Args:
            rgb: ``[m, H, W, 3]`` reference images (uint8 or float in [0, 1]).
            mask: ``[m, H, W]`` bool, the held object's pixels in each image.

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
            self.backbone, jnp.asarray(rgb), size=self.input_size(height, width)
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
        return mean

    def __call__(
        self,
        rgb,
        depth,
        held: HeldObjects,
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
        b, t = _rgb_shape(rgb, 5, "[b, t, H, W, 3]")[:2]
        depth_shape = checks.shape(depth)
        if len(depth_shape) != 4 or depth_shape[:2] != (b, t):
            raise ValueError(
                f"depth must have shape [b, t, H, W] with rgb's [b, t] = {(b, t)}, "
                f"got {depth_shape}"
            )
        checks.floating("depth", depth, 4, "[b, t, H, W] (metres)")
        batch = self.scorer.batch(
            rgb,
            depth,
            held,
            intrinsics=intrinsics,
            held_position=held_position,
            valid=valid,
        )
        return self._score(self.backbone, self.scorer.bundle, batch)

"""Dense feature grids from a ViT, optionally on a finer grid by the shift trick.

A ViT with patch p gives one feature per p × p patch. The original code reached stride 4
by running the backbone on shifted, padded copies of the frame and interleaving the
grids. Here, for stride s (p / s = k an integer), copy ``(jy, jx)`` of a frame is the
frame moved by ``δ_j = s·j − (p − s)/2`` pixels (edge-replicated at the border, so every
copy keeps the frame's shape): its patch ``a`` then covers rows ``[p·a + δ, p·a + δ + p)``,
centred on ``s·(k·a + j + ½)`` — exactly the centre of cell ``i = k·a + j`` of a stride-s
grid of ``k·h`` cells laid over the frame with half-pixel centres (the convention the
scorer's grid → pixel resize uses). All ``k²`` copies have one shape, so they go through
the backbone as one batch (``images_per_chunk`` at a time, in a fixed-size loop) and one
reshape assembles ``[k, k, h, w, c] → [k·h, k·w, c]``. Cost: k² backbone passes.
"""

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp

from jaxrisk.core.chunking import chunked
from jaxrisk.core.geometry import unit
from jaxrisk.core.modes import MatmulDtype, check_mode


@jax.tree_util.register_static
@dataclass(frozen=True)
class DenseConfig:
    """How frames become feature grids (a static pytree: no leaves).

    Attributes:
        target_height: network input height before snapping to the patch size; None keeps
            the frame's height (see :func:`jaxrisk.backbone.preprocess.target_size`).
        stride: output grid stride in pixels: the patch size (no shift trick) or a divisor
            of it with ``(patch − stride)`` even (16 → 8 or 4: 4 or 16 backbone passes).
        images_per_chunk: backbone batch inside the loop; bounds activation memory.
        matmul_dtype: the backbone's matmul inputs, ``float32`` (transformers parity) or
            ``bfloat16`` (about 2× faster here, per-token relative error ~6e-3); ``None``
            (default) follows ``ScoreConfig.matmul_dtype``, the one switch for the whole
            program.
    """

    target_height: int | None = None
    stride: int | None = None
    images_per_chunk: int = 2
    matmul_dtype: MatmulDtype | None = None

    def __post_init__(self):
        if self.target_height is not None and self.target_height < 1:
            raise ValueError(f"DenseConfig.target_height must be ≥ 1, got {self.target_height}")
        if self.stride is not None and self.stride < 1:
            raise ValueError(f"DenseConfig.stride must be ≥ 1, got {self.stride}")
        if self.images_per_chunk < 1:
            raise ValueError(
                f"DenseConfig.images_per_chunk must be ≥ 1, got {self.images_per_chunk}"
            )
        if self.matmul_dtype is not None:
            check_mode("DenseConfig.matmul_dtype", self.matmul_dtype, MatmulDtype)

    def following(self, matmul_dtype: MatmulDtype) -> "DenseConfig":
        """This config with ``matmul_dtype`` filled in where it follows the scoring's."""
        if self.matmul_dtype is not None:
            return self
        return dataclasses.replace(self, matmul_dtype=matmul_dtype)


def shift_offsets(patch: int, stride: int) -> tuple[int, ...]:
    """Pixel offsets ``δ_j = s·j − (p − s)/2`` of the ``k = p / s`` shifted copies per axis."""
    if stride > patch or patch % stride or (patch - stride) % 2:
        raise ValueError(
            f"stride {stride} must divide the patch size {patch} with (patch − stride) even "
            f"(for patch 16: 16, 8 or 4)"
        )
    return tuple(stride * j - (patch - stride) // 2 for j in range(patch // stride))


def fine_factor(patch: tuple[int, int], stride: int | None) -> int:
    """``k = patch / stride``: grid cells per patch side (1 without the shift trick).

    Raises:
        ValueError: a stride the shift trick cannot produce for this patch.
    """
    ph, pw = patch
    if stride is None or (stride == ph and stride == pw):
        return 1
    if ph != pw:
        raise ValueError(f"the shift trick needs square patches, got {patch}")
    return len(shift_offsets(ph, stride))


def shift(image: jax.Array, dy: int, dx: int) -> jax.Array:
    """``out[y, x] = image[clip(y + dy), clip(x + dx)]`` for ``image[H, W, C]`` (edge padding)."""
    height, width = image.shape[:2]
    pad = max(abs(dy), abs(dx))
    padded = jnp.pad(image, ((pad, pad), (pad, pad), (0, 0)), mode="edge")
    return jax.lax.dynamic_slice(padded, (pad + dy, pad + dx, 0), (height, width, image.shape[2]))


def dense_features(
    backbone: Callable[[jax.Array], jax.Array],
    images: jax.Array,
    patch: tuple[int, int],
    stride: int | None = None,
    images_per_chunk: int = 2,
    prepare: Callable[[jax.Array], jax.Array] | None = None,
) -> jax.Array:
    """Feature grids of ``images[N, H, W, C]``, L2-normalised per cell.

    Args:
        backbone: ``[n, H, W, C] → [n, h, w, c]`` patch features (e.g.
            ``DINOv3.patch_features``).
        images: preprocessed frames.
        patch: the backbone's ``(ph, pw)``.
        stride: output stride; None or the patch size for one pass per frame.
        images_per_chunk: backbone batch size inside the loop.
        prepare: applied to each chunk of ``images`` first (e.g. resize + normalise raw
            uint8 frames), so only a chunk of frames is ever held in float.

    Returns:
        ``[N, k·h, k·w, c]`` unit features, ``k = patch / stride``.
    """
    prepare = prepare or (lambda x: x)
    if fine_factor(patch, stride) == 1:
        return unit(chunked(lambda x: backbone(prepare(x)), images, images_per_chunk))
    offsets = shift_offsets(patch[0], stride)
    k = len(offsets)

    def fine(frames):  # [f, H, W, C] → [f, k·h, k·w, c]
        frames = prepare(frames)
        f = frames.shape[0]
        one = lambda img: jnp.stack(  # noqa: E731  [k*k, H, W, C]
            [shift(img, dy, dx) for dy in offsets for dx in offsets]
        )
        copies = jax.vmap(one)(frames).reshape(f * k * k, *frames.shape[1:])
        grids = chunked(backbone, copies, images_per_chunk)  # [f*k*k, h, w, c]
        _, h, w, c = grids.shape
        grids = grids.reshape(f, k, k, h, w, c).transpose(0, 3, 1, 4, 2, 5)  # [f, h, k, w, k, c]
        return grids.reshape(f, h * k, w * k, c)

    # copies exist for a few frames at a time only: memory does not grow with N
    return unit(chunked(fine, images, max(1, images_per_chunk // (k * k))))

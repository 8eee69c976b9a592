"""RGB → DINOv3 input, in JAX (torchvision is not needed).

``preprocess(rgb, size)``: uint8 is scaled by 1/255 (floats are taken as already in
[0, 1]), resized bilinearly with antialiasing (half-pixel centres), then normalised with
the ImageNet mean and standard deviation — the order transformers'
``DINOv3ViTImageProcessor`` uses (rescale → resize → normalise).

Where we differ from that processor, on purpose:

- **Size.** The processor resizes every image to a fixed 224 × 224, distorting the aspect
  ratio. :func:`target_size` keeps the aspect ratio at a chosen height (default: the
  frame's own) and snaps both sides to the nearest multiple of the patch size, so the
  patch grid covers the whole frame; the aspect ratio changes by under half a patch.
- **Kernel.** ``jax.image.resize(method="linear", antialias=True)`` — the same triangle
  filter, widened by the scale factor when shrinking, as torchvision's bilinear
  ``antialias=True``; the two agree to float rounding (``tests/backbone/test_backbone_dense.py``
  measures the difference against ``torch.nn.functional.interpolate``).
- **No rounding to uint8** between steps and no centre crop.
"""

import jax
import jax.numpy as jnp
import numpy as np

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def target_size(
    height: int, width: int, patch: int | tuple[int, int] = 16, target_height: int | None = None
) -> tuple[int, int]:
    """Network input size for an ``height × width`` frame: aspect kept, sides × patch.

    Args:
        height, width: the frame's size in pixels.
        patch: patch size (int or ``(ph, pw)``).
        target_height: the height to resize to before snapping; default the frame's own.

    Returns:
        ``(H', W')``, each the nearest positive multiple of the patch size.
    """
    ph, pw = (patch, patch) if isinstance(patch, int) else patch
    if height < 1 or width < 1:
        raise ValueError(f"frame size must be positive, got {height}×{width}")
    th = height if target_height is None else target_height
    if th < 1:
        raise ValueError(f"target_height must be ≥ 1, got {target_height}")
    out_h = max(ph, int(round(th / ph)) * ph)
    out_w = max(pw, int(round(width * th / height / pw)) * pw)
    return out_h, out_w


def preprocess(rgb: jax.Array, size: tuple[int, int]) -> jax.Array:
    """``rgb[..., H, W, 3]`` (uint8, or float in [0, 1]) → normalised ``[..., H', W', 3]`` float32.

    ``size`` is ``(H', W')``, usually from :func:`target_size`.
    """
    if rgb.ndim < 3 or rgb.shape[-1] != 3:
        raise ValueError(f"rgb must be [..., H, W, 3], got shape {tuple(rgb.shape)}")
    if jnp.issubdtype(rgb.dtype, jnp.integer):
        if rgb.dtype != jnp.uint8:
            raise ValueError(f"integer rgb must be uint8 (0–255), got dtype {rgb.dtype}")
        x = rgb.astype(jnp.float32) / 255.0
    elif jnp.issubdtype(rgb.dtype, jnp.floating):
        x = rgb.astype(jnp.float32)
    else:
        raise ValueError(f"rgb must be uint8 or float in [0, 1], got dtype {rgb.dtype}")
    lead = x.shape[:-3]
    if tuple(x.shape[-3:-1]) != tuple(size):
        x = jax.image.resize(x, (*lead, *size, 3), method="linear", antialias=True)
    mean = np.asarray(IMAGENET_MEAN, np.float32)
    std = np.asarray(IMAGENET_STD, np.float32)
    return (x - mean) / std

"""Preprocessing and dense features: against torch's antialiased resize and a NumPy shift trick."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import nnx

from jaxrisk.backbone import DINOv3, DINOv3Config
from jaxrisk.backbone.dense import DenseConfig, dense_features, shift, shift_offsets
from jaxrisk.backbone.preprocess import IMAGENET_MEAN, IMAGENET_STD, preprocess, target_size


@pytest.mark.parametrize(
    "frame, patch, target, expected",
    [
        ((480, 640), 16, None, (480, 640)),
        ((512, 896), 16, None, (512, 896)),
        ((500, 700), 16, 224, (224, 320)),  # 700·224/500 = 313.6 → 320
        ((100, 30), 16, None, (96, 32)),
        ((10, 10), 16, None, (16, 16)),  # never below one patch
        ((40, 70), (8, 10), None, (40, 70)),
    ],
)
def test_target_size(frame, patch, target, expected):
    assert target_size(*frame, patch, target) == expected


def _torch_processor(img_u8, size):
    """transformers' DINOv3 processor order with torch's kernel: rescale → resize → normalise."""
    torch = pytest.importorskip("torch")
    x = torch.from_numpy(img_u8).permute(0, 3, 1, 2).double() / 255.0
    x = torch.nn.functional.interpolate(
        x, size=size, mode="bilinear", antialias=True, align_corners=False
    )
    mean = torch.tensor(IMAGENET_MEAN, dtype=torch.float64)[:, None, None]
    std = torch.tensor(IMAGENET_STD, dtype=torch.float64)[:, None, None]
    return ((x - mean) / std).permute(0, 2, 3, 1).numpy()


@pytest.mark.parametrize("size", [(48, 80), (120, 96), (160, 272), (120, 200)])
def test_preprocess_matches_torch_antialiased_bilinear(size):
    img = np.random.default_rng(0).integers(0, 256, (2, 120, 200, 3), dtype=np.uint8)
    out = np.asarray(preprocess(jnp.asarray(img), size))
    ref = _torch_processor(img, size)
    assert out.shape == ref.shape
    # float32 rounding of the kernel weights: torch's own float32 path is 4.7e-5 from this
    # float64 reference at 120×200 → 160×272; values span about ±2.6
    assert np.abs(out - ref).max() < 1e-4
    assert np.abs(out - ref).mean() < 5e-6


def test_preprocess_float_input_and_errors():
    img = np.random.default_rng(1).integers(0, 256, (1, 2, 32, 48, 3), dtype=np.uint8)
    a = np.asarray(preprocess(jnp.asarray(img), (16, 32)))
    b = np.asarray(preprocess(jnp.asarray(img, jnp.float32) / 255.0, (16, 32)))
    assert a.shape == (1, 2, 16, 32, 3)
    np.testing.assert_allclose(a, b, atol=1e-6)
    with pytest.raises(ValueError, match="must be uint8"):
        preprocess(jnp.zeros((8, 8, 3), jnp.int16), (8, 8))
    with pytest.raises(ValueError, match=r"rgb must be \[\.\.\., H, W, 3\]"):
        preprocess(jnp.zeros((8, 8, 4), jnp.uint8), (8, 8))


def test_shift_offsets():
    assert shift_offsets(16, 16) == (0,)
    assert shift_offsets(16, 8) == (-4, 4)
    assert shift_offsets(16, 4) == (-6, -2, 2, 6)
    for bad in (3, 6, 32):
        with pytest.raises(ValueError, match="must divide the patch size"):
            shift_offsets(16, bad)


@pytest.mark.slow
def test_shift_is_an_edge_padded_translation():
    img = np.random.default_rng(2).normal(size=(9, 11, 2)).astype(np.float32)
    out = np.asarray(shift(jnp.asarray(img), -3, 2))
    rows = np.clip(np.arange(9) - 3, 0, 8)
    cols = np.clip(np.arange(11) + 2, 0, 10)
    np.testing.assert_array_equal(out, img[rows][:, cols])


def _patch_mean(p):
    """A toy backbone whose feature is the patch's mean pixel: known answer for any shift."""

    def backbone(x):  # [n, H, W, C] → [n, h, w, C]
        n, hh, ww, c = x.shape
        return x.reshape(n, hh // p, p, ww // p, p, c).mean((2, 4))

    return backbone


def _window_means(img, p, s):
    """float64 reference: the p × p window centred on each stride-s cell, edge-clamped."""
    hh, ww, c = img.shape
    out = np.zeros((hh // s, ww // s, c))
    for i in range(hh // s):
        rows = np.clip(np.arange(p) + s * i + s // 2 - p // 2, 0, hh - 1)
        for j in range(ww // s):
            cols = np.clip(np.arange(p) + s * j + s // 2 - p // 2, 0, ww - 1)
            out[i, j] = img[rows][:, cols].reshape(-1, c).mean(0)
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


@pytest.mark.slow
@pytest.mark.parametrize("stride, chunk", [(16, 2), (8, 3), (4, 5), (4, 16)])
def test_shift_trick_assembles_the_stride_grid(stride, chunk):
    rng = np.random.default_rng(3)
    images = rng.uniform(0.1, 1.0, size=(3, 32, 48, 3)).astype(np.float32)
    out = np.asarray(dense_features(_patch_mean(16), jnp.asarray(images), (16, 16), stride, chunk))
    assert out.shape == (3, 32 // stride, 48 // stride, 3)
    for n in range(3):
        np.testing.assert_allclose(out[n], _window_means(images[n], 16, stride), atol=2e-6)


@pytest.mark.slow
def test_shift_trick_with_a_vit_places_each_shifted_pass():
    model = DINOv3(DINOv3Config.tiny(), rngs=nnx.Rngs(0))  # patch 8
    images = np.random.default_rng(4).normal(size=(1, 16, 24, 3)).astype(np.float32)
    fine = np.asarray(dense_features(model.patch_features, jnp.asarray(images), (8, 8), 4, 2))
    assert fine.shape == (1, 4, 6, 32)
    for jy, dy in enumerate(shift_offsets(8, 4)):
        for jx, dx in enumerate(shift_offsets(8, 4)):
            moved = shift(jnp.asarray(images[0]), dy, dx)[None]
            grid = np.asarray(model.patch_features(moved))[0]
            grid = grid / np.linalg.norm(grid, axis=-1, keepdims=True)
            np.testing.assert_allclose(fine[0, jy::2, jx::2], grid, atol=2e-6)


def test_dense_config_validation():
    with pytest.raises(ValueError, match="images_per_chunk"):
        DenseConfig(images_per_chunk=0)
    with pytest.raises(ValueError, match="target_height"):
        DenseConfig(target_height=0)


@pytest.mark.slow
def test_dense_features_is_jittable_and_unit():
    model = DINOv3(DINOv3Config.tiny(), rngs=nnx.Rngs(1))
    images = jnp.asarray(np.random.default_rng(5).normal(size=(5, 16, 16, 3)), jnp.float32)
    out = jax.jit(lambda x: dense_features(model.patch_features, x, (8, 8), None, 2))(images)
    np.testing.assert_allclose(np.linalg.norm(np.asarray(out), axis=-1), 1.0, atol=1e-5)
    direct = np.asarray(model.patch_features(images))
    direct = direct / np.linalg.norm(direct, axis=-1, keepdims=True)
    np.testing.assert_allclose(np.asarray(out), direct, atol=2e-6)

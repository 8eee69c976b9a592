"""RGB-D → values in one jitted call: equals backbone features fed to the core scorer."""

import jax
import numpy as np
import pytest
from flax import nnx

from jaxrisk import RiskFieldConfig, ScoreConfig, Scorer, held_objects, random_bundle
from jaxrisk.backbone import DINOv3, DINOv3Config
from jaxrisk.backbone.dense import DenseConfig, dense_features
from jaxrisk.backbone.preprocess import preprocess
from jaxrisk.backbone.rgbd import RGBDScorer, score_rgbd
from tests.conftest import CATEGORIES

B, T, H, W = 2, 3, 40, 56  # rgb 40×56 → network input 40×56 → 5×7 grid (patch 8)


@pytest.fixture(scope="module")
def backbone():
    return DINOv3(DINOv3Config.tiny(), rngs=nnx.Rngs(0))


@pytest.fixture(scope="module")
def bundle():
    return random_bundle(RiskFieldConfig.tiny(), CATEGORIES, centroids_per_category=2, seed=3)


@pytest.fixture(scope="module")
def batch():
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (B, T, H, W, 3), dtype=np.uint8)
    depth = rng.uniform(0.2, 1.2, (B, T, 20, 28)).astype(np.float32)  # coarser than rgb
    depth[0, 1, :5] = 0.0  # invalid rows are data
    depth[1, 2] = np.nan  # a whole invalid frame
    k = np.array([28.0, 28.0, 14.0, 10.0], np.float32)
    pos = rng.uniform(-0.2, 0.2, (B, T, 2, 3)).astype(np.float32)
    pos[..., 2] += 0.5
    return dict(rgb=rgb, depth=depth, intrinsics=k, held_position=pos)


@pytest.fixture(scope="module")
def rgbd(backbone, bundle):
    return RGBDScorer(backbone, bundle, ScoreConfig(), DenseConfig(images_per_chunk=4))


@pytest.mark.slow
def test_end_to_end_equals_features_then_scorer(rgbd, backbone, bundle, batch):
    held = held_objects(rgbd.scorer.bundle, names=["solo cup", "knife"])
    kw = dict(intrinsics=batch["intrinsics"], held_position=batch["held_position"])
    result = rgbd(batch["rgb"], batch["depth"], held, **kw)
    # independent route: preprocess, backbone, normalise, core scorer — separate calls
    x = preprocess(batch["rgb"].reshape(B * T, H, W, 3), (H, W))
    grid = np.asarray(backbone.patch_features(x))
    grid = grid / np.linalg.norm(grid, axis=-1, keepdims=True)
    features = grid.reshape(B, T, 5, 7, 32)
    np.testing.assert_allclose(np.asarray(rgbd.features(batch["rgb"])), features, atol=2e-6)
    ref = Scorer(bundle, ScoreConfig())(features, batch["depth"], held, **kw)
    np.testing.assert_allclose(result.frame_values, ref.frame_values, atol=2e-5)
    np.testing.assert_array_equal(result.frame_valid, ref.frame_valid)
    assert not np.asarray(result.frame_valid)[1, 2].any()
    assert np.isfinite(np.asarray(result.trajectory_values)).all()
    np.testing.assert_array_equal(result.ranking, ref.ranking)


@pytest.mark.slow
def test_frame_chunks_do_not_change_values(rgbd, backbone, bundle, batch):
    held = held_objects(rgbd.scorer.bundle, names=["solo cup", "knife"])
    kw = dict(intrinsics=batch["intrinsics"], held_position=batch["held_position"])
    one = rgbd(batch["rgb"], batch["depth"], held, **kw)
    # b·t = 6 frames in chunks of 4: the last chunk overlaps the first
    four = RGBDScorer(backbone, bundle, ScoreConfig(frames_per_chunk=4), DenseConfig())
    np.testing.assert_allclose(
        four(batch["rgb"], batch["depth"], held, **kw).frame_values, one.frame_values, atol=2e-6
    )


@pytest.mark.slow
def test_second_call_does_not_retrace(backbone, bundle, batch, monkeypatch):
    import jaxrisk.backbone.rgbd as module

    traces = []

    def counted(*args, **kwargs):  # runs once per trace of the jitted program
        traces.append(1)
        return score_rgbd(*args, **kwargs)

    program = jax.jit(counted, static_argnames=("config", "dense"))
    monkeypatch.setattr(module, "_SCORE_RGBD", program)
    rgbd = RGBDScorer(backbone, bundle, ScoreConfig(), DenseConfig(images_per_chunk=4))
    held = held_objects(rgbd.scorer.bundle, names=["laptop"])
    kw = dict(intrinsics=batch["intrinsics"], held_position=batch["held_position"][:, :, :1])
    rgbd(batch["rgb"], batch["depth"], held, **kw)
    rgbd(
        batch["rgb"][::-1].copy(),
        batch["depth"] + 0.1,
        held_objects(rgbd.scorer.bundle, names=["knife"]),
        **kw,
    )
    assert len(traces) == 1
    again = RGBDScorer(backbone, bundle, ScoreConfig(), DenseConfig(images_per_chunk=4))
    again(batch["rgb"], batch["depth"], held, **kw)  # another scorer, equal configs
    assert len(traces) == 1  # shares the compiled program


@pytest.mark.slow
def test_held_from_reference_images(rgbd, batch):
    ref_rgb = batch["rgb"][0, :2]  # [m=2, H, W, 3]
    mask = np.zeros((2, H, W), bool)
    mask[0] = True  # whole image: the plain mean of all cells
    mask[1, :16, :24] = True  # exactly the top-left 2×3 cells of the 5×7 grid
    feats = rgbd.reference_features(ref_rgb, mask)
    held = held_objects(rgbd.scorer.bundle, names=["solo cup", "knife"], features=feats)
    grid = np.asarray(rgbd.features(batch["rgb"][:1, :2]))[0]  # [2, 5, 7, c]
    want0 = grid[0].reshape(-1, 32).mean(0)
    want1 = grid[1, :2, :3].reshape(-1, 32).mean(0)
    want = np.stack([want0, want1])
    want /= np.linalg.norm(want, axis=-1, keepdims=True)
    np.testing.assert_allclose(np.asarray(held.features), want, atol=1e-5)
    assert held.names == ("solo cup", "knife")
    unnamed = held_objects(rgbd.scorer.bundle, features=feats)  # classified by the object LUT
    assert unnamed.m == 2 and len(unnamed.names) == 2


@pytest.mark.slow
def test_shift_trick_end_to_end_images(backbone, bundle, batch):
    rgbd = RGBDScorer(
        backbone,
        bundle,
        ScoreConfig(distance="depth", outputs="images"),
        DenseConfig(stride=4, images_per_chunk=8),
    )
    assert rgbd.grid_shape(H, W) == (10, 14)
    result = rgbd(
        batch["rgb"][:1, :2], batch["depth"][:1, :2], held_objects(rgbd.scorer.bundle, ["solo cup"])
    )
    assert result.images.risk.shape == (1, 2, 1, 20, 28)
    assert np.isfinite(np.asarray(result.images.risk)).all()
    assert np.isfinite(np.asarray(result.frame_values)).all()
    features = rgbd.features(batch["rgb"][:1, :2])
    assert features.shape == (1, 2, 10, 14, 32)


@pytest.mark.slow
def test_bad_input(rgbd, backbone, batch):
    held = held_objects(rgbd.scorer.bundle, names=["laptop"])
    with pytest.raises(ValueError, match=r"rgb must have shape \[b, t, H, W, 3\]"):
        rgbd(batch["rgb"][0], batch["depth"], held)
    with pytest.raises(ValueError, match="depth must have shape"):
        rgbd(batch["rgb"], batch["depth"][:1], held)
    with pytest.raises(TypeError, match="rgb must be uint8"):
        rgbd(batch["rgb"].astype(np.int32), batch["depth"], held)
    bad = batch["rgb"].astype(np.float32) / 255.0
    bad[0, 0, 0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="rgb must be finite"):
        rgbd(bad, batch["depth"], held)
    with pytest.raises(ValueError, match="intrinsics"):
        rgbd(batch["rgb"], batch["depth"], held)
    with pytest.raises(ValueError, match="masks \\[1\\] are empty"):
        rgbd.reference_features(
            batch["rgb"][0, :2], np.stack([np.ones((H, W), bool), np.zeros((H, W), bool)])
        )
    with pytest.raises(ValueError, match="stride 3 must divide the patch size 8"):
        RGBDScorer(backbone, rgbd.scorer.bundle, dense=DenseConfig(stride=3))
    other = random_bundle(RiskFieldConfig.tiny(features=64), CATEGORIES, seed=1)
    with pytest.raises(ValueError, match="backbone gives c = 32 .* expects 64"):
        RGBDScorer(backbone, other)


@pytest.mark.slow
def test_dense_features_of_the_pipeline_match_dense_module(backbone, batch):
    frames = batch["rgb"][0]  # [T, H, W, 3]
    a = dense_features(
        backbone.patch_features, frames, (8, 8), 4, 3, prepare=lambda x: preprocess(x, (H, W))
    )
    b = dense_features(backbone.patch_features, preprocess(frames, (H, W)), (8, 8), 4, 5)
    np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=2e-6)


@pytest.mark.slow
def test_one_matmul_switch_for_both_networks(backbone, bundle, batch):
    """ScoreConfig.matmul_dtype sets the backbone's too, unless DenseConfig names its own."""
    fast = RGBDScorer(backbone, bundle, ScoreConfig(matmul_dtype="bfloat16"), DenseConfig())
    assert fast.dense.matmul_dtype == "bfloat16"
    pinned = DenseConfig(matmul_dtype="float32")
    kept = RGBDScorer(backbone, bundle, ScoreConfig(matmul_dtype="bfloat16"), pinned)
    assert kept.dense == pinned
    x = preprocess(batch["rgb"][0, :1], (H, W))
    want = np.asarray(backbone.patch_features(x, matmul_dtype="bfloat16"))
    want = want / np.linalg.norm(want, axis=-1, keepdims=True)
    got = np.asarray(fast.features(batch["rgb"][:1, :1]))[0]
    np.testing.assert_allclose(got, want, atol=2e-6)
    f32 = np.asarray(RGBDScorer(backbone, bundle).features(batch["rgb"][:1, :1]))[0]
    assert not np.allclose(got, f32, atol=1e-5)  # the bfloat16 backbone really ran

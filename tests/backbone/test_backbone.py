"""DINOv3 backbone: parity with transformers' PyTorch DINOv3ViTModel, and loading errors.

Reference: ``transformers.DINOv3ViTModel`` (eval, float32) on small random configs saved
with ``save_pretrained`` and loaded offline. Tolerance: per-token relative error
‖Δ‖ / ‖ref‖ ≤ 1e-5 (float32 rounding through a few layers is ~1e-6).
"""

import json
import os
import shutil

import jax
import numpy as np
import pytest

torch = pytest.importorskip("torch")
transformers = pytest.importorskip("transformers")

from jaxrisk.backbone import DINOv3, DINOv3Config  # noqa: E402
from jaxrisk.backbone.loading import read_safetensors  # noqa: E402
from tests.torch_helpers import tiny_dinov3  # noqa: E402

VARIANTS = {
    # exact-GELU MLP, 2 registers, no key bias (the hub ViTs' options)
    "gelu_registers": dict(num_register_tokens=2, use_gated_mlp=False, hidden_act="gelu"),
    # SwiGLU MLP, no registers, every bias switched around
    "swiglu_plain": dict(
        num_register_tokens=0,
        use_gated_mlp=True,
        hidden_act="silu",
        key_bias=True,
        proj_bias=False,
        mlp_bias=False,
        layer_norm_eps=1e-6,
    ),
}
SHAPES = [(32, 32), (40, 72), (44, 75)]  # square, non-square, not a patch multiple (cropped)


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    out = {}
    for i, (name, options) in enumerate(VARIANTS.items()):
        model = tiny_dinov3(i, **options)
        path = tmp_path_factory.mktemp(name)
        model.save_pretrained(path)
        out[name] = (model, str(path))
    return out


@pytest.fixture(scope="module")
def loaded(saved):
    return {name: DINOv3.from_pretrained(path) for name, (_, path) in saved.items()}


def _relative(out, ref):
    return np.linalg.norm(out - ref, axis=-1) / np.linalg.norm(ref, axis=-1)


@pytest.mark.slow
@pytest.mark.parametrize("variant", list(VARIANTS))
@pytest.mark.parametrize("shape", SHAPES)
def test_every_token_matches_transformers(saved, loaded, variant, shape):
    torch_model, _ = saved[variant]
    x = np.random.default_rng(1).normal(size=(2, 3, *shape)).astype(np.float32)
    with torch.no_grad():
        ref = torch_model(pixel_values=torch.from_numpy(x)).last_hidden_state.numpy()
    out = np.asarray(jax.jit(loaded[variant].__call__)(x))
    assert out.shape == ref.shape  # [b, 1 + registers + h*w, c]
    assert _relative(out, ref).max() <= 1e-5


@pytest.mark.slow
def test_patch_features_are_the_patch_tokens_as_a_grid(loaded):
    model = loaded["gelu_registers"]
    x = np.random.default_rng(2).normal(size=(1, 40, 72, 3)).astype(np.float32)
    tokens = np.asarray(model.tokens(x))
    grid = np.asarray(model.patch_features(x))
    assert grid.shape == (1, 5, 9, 32)
    np.testing.assert_array_equal(grid.reshape(1, 45, 32), tokens[:, 3:])


@pytest.mark.slow
def test_config_round_trips_with_transformers(saved):
    _, path = saved["swiglu_plain"]
    with open(os.path.join(path, "config.json")) as f:
        cfg = DINOv3Config.from_hf(json.load(f))
    assert cfg.use_gated_mlp and cfg.key_bias and not cfg.mlp_bias
    assert cfg.patch_size == (8, 8) and cfg.layer_norm_eps == 1e-6
    again = transformers.DINOv3ViTConfig(**cfg.to_hf())
    assert DINOv3Config.from_hf(again.to_dict()) == cfg


@pytest.mark.slow
def test_both_layer_spellings_load(saved):
    _, path = saved["gelu_registers"]
    hub = read_safetensors(path)  # "layer.N." as on the hub
    memory = {("model." + k if k.startswith("layer.") else k): v for k, v in hub.items()}
    wrapped = {"model." + k: v for k, v in hub.items()}  # under a task model's prefix
    cfg = DINOv3Config.from_hf(saved["gelu_registers"][0].config.to_dict())
    x = np.random.default_rng(4).normal(size=(1, 3, 16, 24)).astype(np.float32)
    want = np.asarray(DINOv3.from_state_dict(hub, cfg)(x))
    for state in (memory, wrapped):
        np.testing.assert_array_equal(np.asarray(DINOv3.from_state_dict(state, cfg)(x)), want)


@pytest.mark.slow
def test_sharded_checkpoint_and_in_memory_names(saved, tmp_path):
    torch_model, _ = saved["gelu_registers"]
    torch_model.save_pretrained(tmp_path, max_shard_size="20KB")
    assert os.path.isfile(tmp_path / "model.safetensors.index.json")
    model = DINOv3.from_pretrained(str(tmp_path))
    x = np.random.default_rng(3).normal(size=(1, 3, 32, 32)).astype(np.float32)
    with torch.no_grad():
        ref = torch_model(pixel_values=torch.from_numpy(x)).last_hidden_state.numpy()
    assert _relative(np.asarray(model(x)), ref).max() <= 1e-5
    # the in-memory state dict (transformers 5: "model.layer.N.") loads as well as the file's
    state = {k: v.numpy() for k, v in torch_model.state_dict().items()}
    cfg = DINOv3Config.from_hf(torch_model.config.to_dict())
    np.testing.assert_array_equal(
        np.asarray(DINOv3.from_state_dict(state, cfg)(x)), np.asarray(model(x))
    )


# --- loading errors -----------------------------------------------------------------------


def _copy(saved, tmp_path, variant="gelu_registers"):
    dst = tmp_path / "ckpt"
    shutil.copytree(saved[variant][1], dst)
    return dst


def _edit_config(path, **changes):
    with open(path / "config.json") as f:
        cfg = json.load(f)
    cfg.update(changes)
    with open(path / "config.json", "w") as f:
        json.dump(cfg, f)


@pytest.mark.slow
def test_missing_directory_and_files(saved, tmp_path):
    with pytest.raises(FileNotFoundError, match="neither a checkpoint directory nor a hub id"):
        DINOv3.from_pretrained(str(tmp_path / "no" / "such" / "dir"))
    ckpt = _copy(saved, tmp_path)
    os.remove(ckpt / "model.safetensors")
    with pytest.raises(FileNotFoundError, match="no model.safetensors"):
        DINOv3.from_pretrained(str(ckpt))
    os.remove(ckpt / "config.json")
    with pytest.raises(FileNotFoundError, match="no config.json"):
        DINOv3.from_pretrained(str(ckpt))


def test_hub_id_offline_is_a_clear_error(monkeypatch, tmp_path):
    import huggingface_hub

    # huggingface_hub reads HF_HUB_OFFLINE at import; set its constant, and an empty cache
    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_OFFLINE", True)
    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_CACHE", str(tmp_path))
    with pytest.raises(OSError, match="gated") as err:
        DINOv3.from_pretrained("facebook/dinov3-nonexistent-test-model")
    assert "facebook/dinov3-nonexistent-test-model" in str(err.value)


@pytest.mark.slow
def test_wrong_shapes_are_listed(saved, tmp_path):
    ckpt = _copy(saved, tmp_path)
    _edit_config(ckpt, intermediate_size=64)
    with pytest.raises(ValueError, match="shape mismatches") as err:
        DINOv3.from_pretrained(str(ckpt))
    msg = str(err.value)
    assert "layer.0.mlp.up_proj.weight: got (48, 32), expected (64, 32)" in msg
    assert "layer.1.mlp.down_proj.weight" in msg


@pytest.mark.slow
def test_missing_and_unexpected_tensors_are_listed(saved, tmp_path):
    from safetensors.numpy import save_file

    ckpt = _copy(saved, tmp_path)
    state = read_safetensors(str(ckpt))
    del state["layer.1.norm2.bias"]
    state["layer.0.attention.k_proj.bias"] = np.zeros(32, np.float32)  # config: no key bias
    save_file(state, str(ckpt / "model.safetensors"))
    with pytest.raises(ValueError) as err:
        DINOv3.from_pretrained(str(ckpt))
    msg = str(err.value)
    assert "missing tensors ['layer.1.norm2.bias']" in msg
    assert "unexpected tensors ['layer.0.attention.k_proj.bias']" in msg


@pytest.mark.slow
def test_more_layers_in_config_than_in_file(saved, tmp_path):
    ckpt = _copy(saved, tmp_path)
    _edit_config(ckpt, num_hidden_layers=3)
    with pytest.raises(ValueError, match=r"missing tensors \['layer\.2\."):
        DINOv3.from_pretrained(str(ckpt))


@pytest.mark.slow
@pytest.mark.parametrize(
    "changes, message",
    [
        (dict(model_type="dinov3_convnext"), "only 'dinov3_vit'"),
        (dict(hidden_act="quick_gelu"), "hidden_act 'quick_gelu' is not supported"),
        (dict(num_attention_heads=16), "must be a multiple of 4"),
        (dict(num_attention_heads=3), "divisible by num_attention_heads"),
        (dict(layer_norm_eps=0.0), "layer_norm_eps must be > 0"),
    ],
)
def test_unsupported_config_options(saved, tmp_path, changes, message):
    ckpt = _copy(saved, tmp_path)
    _edit_config(ckpt, **changes)
    with pytest.raises(ValueError, match=message) as err:
        DINOv3.from_pretrained(str(ckpt))
    assert "config.json" in str(err.value)


@pytest.mark.slow
def test_corrupt_weights_file(saved, tmp_path):
    ckpt = _copy(saved, tmp_path)
    with open(ckpt / "model.safetensors", "r+b") as f:
        f.truncate(100)
    with pytest.raises(ValueError, match="cannot read .* as safetensors"):
        DINOv3.from_pretrained(str(ckpt))


@pytest.mark.slow
def test_bad_image_input(loaded):
    model = loaded["gelu_registers"]
    with pytest.raises(ValueError, match=r"images must be \[b, H, W, 3\], got shape \(1, 32, 32\)"):
        model.tokens(np.zeros((1, 32, 32), np.float32))
    with pytest.raises(ValueError, match="smaller than one"):
        model.tokens(np.zeros((1, 4, 32, 3), np.float32))


@pytest.mark.slow
def test_hub_id_loads_from_the_local_cache_offline(saved, tmp_path, monkeypatch):
    """A hub id goes through huggingface_hub.snapshot_download; offline it uses the cache."""
    import huggingface_hub

    commit = "0123456789abcdef0123456789abcdef01234567"
    repo = tmp_path / "models--someone--tiny-dinov3"
    (repo / "refs").mkdir(parents=True)
    (repo / "refs" / "main").write_text(commit)
    shutil.copytree(saved["gelu_registers"][1], repo / "snapshots" / commit)
    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_CACHE", str(tmp_path))
    model = DINOv3.from_pretrained("someone/tiny-dinov3")
    x = np.random.default_rng(5).normal(size=(1, 3, 16, 16)).astype(np.float32)
    local = DINOv3.from_pretrained(saved["gelu_registers"][1])
    np.testing.assert_array_equal(np.asarray(model(x)), np.asarray(local(x)))

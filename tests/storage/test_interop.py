"""Importing checkpoints written in the original authors' format."""

import numpy as np
import pytest
import torch
from flax import nnx

from jaxrisk.core.likelihood import RiskField, RiskFieldConfig
from jaxrisk.storage.interop import load_original_checkpoint, riskfield_to_state_dict
from tests.torch_reference import TorchRiskField

CFG = RiskFieldConfig(features=48, heads=6, layers=2, projection=12, hidden=16, controls=10)


@pytest.fixture(scope="module")
def original(tmp_path_factory):
    """A torch module as the original code would train it, saved in its format."""
    torch.manual_seed(0)
    net = TorchRiskField(
        features=48, heads=6, layers=2, projection=12, hidden=16, controls=10
    ).eval()
    path = tmp_path_factory.mktemp("ckpt") / "best.pt"
    torch.save(
        {
            "model": net.state_dict(),
            "cfg": {"model": {"num_heads": 6, "max_dist": 0.4}},
            "epoch": 49,
            "K": 10,
            "val_loss": 0.0123,
        },
        path,
    )
    return net, path


def test_round_trip_equals_pytorch_outputs(original, rng):
    net, path = original
    model = load_original_checkpoint(path)
    assert model.cfg.heads == 6 and model.cfg.max_distance == 0.4 and model.cfg.features == 48
    a = rng.normal(size=(20, 48)).astype(np.float32)
    b = rng.normal(size=(20, 48)).astype(np.float32)
    with torch.no_grad():
        ref = net(torch.tensor(a), torch.tensor(b)).numpy()
    np.testing.assert_allclose(np.asarray(model(a, b)), ref, rtol=1e-5, atol=0)
    # export gives back the original tensors exactly
    sd = riskfield_to_state_dict(model)
    for k, v in net.state_dict().items():
        assert np.array_equal(sd[k], v.numpy()), k


def test_overrides_and_bare_state_dict(original, tmp_path):
    net, _ = original
    path = tmp_path / "bare.pt"
    torch.save(net.state_dict(), path)
    model = load_original_checkpoint(path, heads=6, max_distance=0.7)
    assert model.cfg.max_distance == 0.7


def test_truncated_file_is_a_clear_error(original, tmp_path):
    _, path = original
    bad = tmp_path / "truncated.pt"
    bad.write_bytes(path.read_bytes()[:1000])
    with pytest.raises(ValueError, match="cannot read .*truncated.pt"):
        load_original_checkpoint(bad)
    with pytest.raises(FileNotFoundError):
        load_original_checkpoint(tmp_path / "nope.pt")


def test_missing_and_mismatched_keys_are_listed(original, tmp_path):
    net, _ = original
    sd = dict(net.state_dict())
    del sd["attn_layers.1.ff2.bias"]
    sd["attn_layers.0.ff1.weight"] = torch.zeros(48, 47)
    sd["extra.weight"] = torch.zeros(1)
    path = tmp_path / "broken.pt"
    torch.save({"model": sd, "cfg": {"heads": 6}}, path)
    with pytest.raises(ValueError) as err:
        load_original_checkpoint(path)
    msg = str(err.value)
    assert "attn_layers.1.ff2.bias" in msg and "extra.weight" in msg
    assert "attn_layers.0.ff1.weight: got (48, 47), expected (48, 48)" in msg


def test_not_a_checkpoint(tmp_path):
    path = tmp_path / "other.pt"
    torch.save({"optimizer": {}}, path)
    with pytest.raises(ValueError, match="not an original RiskField checkpoint"):
        load_original_checkpoint(path)


def test_arbitrary_pickles_are_refused(tmp_path):
    path = tmp_path / "evil.pt"
    torch.save({"model": {}, "cfg": RiskFieldConfig()}, path)  # a class, not plain data
    with pytest.raises(ValueError, match="weights-only"):
        load_original_checkpoint(path)


def test_jax_model_weights_survive_export(rng):
    model = RiskField(CFG, rngs=nnx.Rngs(0))
    net = TorchRiskField(features=48, heads=6, layers=2, projection=12, hidden=16).eval()
    net.load_state_dict({k: torch.tensor(v) for k, v in riskfield_to_state_dict(model).items()})
    a = rng.normal(size=(5, 48)).astype(np.float32)
    with torch.no_grad():
        ref = net(torch.tensor(a), torch.tensor(a[::-1].copy())).numpy()
    np.testing.assert_allclose(np.asarray(model(a, a[::-1])), ref, rtol=1e-5)


def test_cfg_values_and_tensor_dtypes_are_checked(original, tmp_path):
    net, _ = original
    for cfg, match in (({"num_heads": True}, "heads must be"), ({"num_heads": -3}, "heads")):
        path = tmp_path / "cfg.pt"
        torch.save({"model": net.state_dict(), "cfg": cfg}, path)
        with pytest.raises(ValueError, match=match):
            load_original_checkpoint(path)
    for dtype in (torch.int32, torch.complex64, torch.bool):
        sd = dict(net.state_dict())
        sd["input_proj.weight"] = sd["input_proj.weight"].to(dtype)
        torch.save({"model": sd, "cfg": {"num_heads": 6}}, tmp_path / "dtype.pt")
        with pytest.raises(ValueError, match=f"'input_proj.weight' is {dtype}"):
            load_original_checkpoint(tmp_path / "dtype.pt")
    sd = dict(net.state_dict())
    sd["mlp.0.bias"] = torch.full_like(sd["mlp.0.bias"], float("nan"))
    torch.save({"model": sd, "cfg": {"num_heads": 6}}, tmp_path / "nan.pt")
    with pytest.raises(ValueError, match=r"NaN or inf: \['mlp.0.bias'\]"):
        load_original_checkpoint(tmp_path / "nan.pt")

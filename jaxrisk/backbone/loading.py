"""Load transformers DINOv3 ViT checkpoints (config.json + safetensors) without torch.

A checkpoint is a directory written by ``save_pretrained`` (``config.json`` and either
``model.safetensors`` or shards listed in ``model.safetensors.index.json``) or a hub id,
fetched with ``huggingface_hub.snapshot_download`` (which honours ``HF_HUB_OFFLINE`` and
the local cache; DINOv3 repos are gated: accept the licence and log in first). Tensor
names are transformers' ``DINOv3ViTModel`` ones, in either spelling transformers uses
(``layer.N.`` as on the hub, ``model.layer.N.`` in memory), optionally under a
``model.`` prefix of a task model. ``embeddings.mask_token`` (pre-training only) is read
and ignored.
"""

import json
import os
import re
from collections.abc import Mapping

import jax.numpy as jnp
import numpy as np
from flax import nnx

from jaxrisk.backbone.config import DINOv3Config
from jaxrisk.backbone.model import DINOv3

_WEIGHTS = "model.safetensors"
_INDEX = "model.safetensors.index.json"


def expected_shapes(cfg: DINOv3Config) -> dict[str, tuple[int, ...]]:
    """transformers tensor name → shape, for every tensor a checkpoint of ``cfg`` holds."""
    c, i = cfg.hidden_size, cfg.intermediate_size
    ph, pw = cfg.patch_size
    out = {
        "embeddings.cls_token": (1, 1, c),
        "embeddings.mask_token": (1, 1, c),
        "embeddings.register_tokens": (1, cfg.num_register_tokens, c),
        "embeddings.patch_embeddings.weight": (c, cfg.num_channels, ph, pw),
        "embeddings.patch_embeddings.bias": (c,),
        "norm.weight": (c,),
        "norm.bias": (c,),
    }
    biases = dict(q=cfg.query_bias, k=cfg.key_bias, v=cfg.value_bias, o=cfg.proj_bias)
    mlp = ("gate_proj", "up_proj") if cfg.use_gated_mlp else ("up_proj",)
    for n in range(cfg.num_hidden_layers):
        p = f"layer.{n}."
        for norm in ("norm1", "norm2"):
            out[p + norm + ".weight"] = (c,)
            out[p + norm + ".bias"] = (c,)
        for proj, has_bias in biases.items():
            out[p + f"attention.{proj}_proj.weight"] = (c, c)
            if has_bias:
                out[p + f"attention.{proj}_proj.bias"] = (c,)
        for name in mlp:
            out[p + f"mlp.{name}.weight"] = (i, c)
        out[p + "mlp.down_proj.weight"] = (c, i)
        if cfg.mlp_bias:
            for name in mlp:
                out[p + f"mlp.{name}.bias"] = (i,)
            out[p + "mlp.down_proj.bias"] = (c,)
        out[p + "layer_scale1.lambda1"] = (c,)
        out[p + "layer_scale2.lambda1"] = (c,)
    return out


def canonical_names(state: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Hub spelling: drop a task model's ``model.`` prefix; ``model.layer.`` → ``layer.``."""
    if any(k.startswith("model.embeddings.") for k in state):
        state = {k.removeprefix("model."): v for k, v in state.items()}
    return {re.sub(r"^model\.layer\.", "layer.", k): v for k, v in state.items()}


def check_state(state: Mapping[str, np.ndarray], cfg: DINOv3Config, source: str = "") -> None:
    """Raise a ValueError listing missing, unexpected and mis-shaped tensors, if any."""
    expected = expected_shapes(cfg)
    if cfg.num_register_tokens == 0 and "embeddings.register_tokens" not in state:
        expected.pop("embeddings.register_tokens")
    if "embeddings.mask_token" not in state:
        expected.pop("embeddings.mask_token")
    missing = sorted(set(expected) - set(state))
    unexpected = sorted(set(state) - set(expected))
    mismatched = [
        f"{k}: got {tuple(state[k].shape)}, expected {expected[k]}"
        for k in sorted(set(expected) & set(state))
        if tuple(state[k].shape) != expected[k]
    ]
    if missing or unexpected or mismatched:
        parts = []
        if missing:
            parts.append(f"missing tensors {_short(missing)}")
        if unexpected:
            parts.append(f"unexpected tensors {_short(unexpected)}")
        if mismatched:
            parts.append("shape mismatches: " + "; ".join(_short(mismatched)))
        where = f"{source}: " if source else ""
        raise ValueError(
            f"{where}checkpoint does not fit its config (hidden_size={cfg.hidden_size}, "
            f"layers={cfg.num_hidden_layers}, heads={cfg.num_attention_heads}, "
            f"registers={cfg.num_register_tokens}, gated_mlp={cfg.use_gated_mlp}): "
            + ", ".join(parts)
        )


def _short(items: list[str], limit: int = 12) -> list[str]:
    return items if len(items) <= limit else [*items[:limit], f"... {len(items) - limit} more"]


def from_state_dict(state: Mapping[str, np.ndarray], cfg: DINOv3Config) -> DINOv3:
    """A :class:`DINOv3` holding transformers-named weights (NumPy arrays, any float dtype).

    Raises:
        ValueError: listing every missing, unexpected and wrongly shaped tensor.
    """
    state = canonical_names(state)
    check_state(state, cfg)
    f32 = lambda k: np.asarray(state[k], np.float32)  # noqa: E731
    zeros = lambda k, n: f32(k) if k in state else np.zeros((n,), np.float32)  # noqa: E731
    model = nnx.eval_shape(lambda: DINOv3(cfg, rngs=nnx.Rngs(0)))  # no random init cost
    c = cfg.hidden_size
    put = lambda var, value: var.set_value(jnp.asarray(value))  # noqa: E731
    kernel = f32("embeddings.patch_embeddings.weight").transpose(2, 3, 1, 0)  # [ph, pw, C, c]
    put(model.patch_kernel, kernel.reshape(-1, c))
    put(model.patch_bias, f32("embeddings.patch_embeddings.bias"))
    put(model.cls_token, f32("embeddings.cls_token").reshape(1, c))
    registers = (
        f32("embeddings.register_tokens")
        if "embeddings.register_tokens" in state
        else np.zeros((1, 0, c), np.float32)
    )
    put(model.register_tokens, registers.reshape(-1, c))
    put(model.norm.scale, f32("norm.weight"))
    put(model.norm.bias, f32("norm.bias"))
    mlp_in = ("gate_proj", "up_proj") if cfg.use_gated_mlp else ("up_proj",)
    i = cfg.intermediate_size
    for n, layer in enumerate(model.layers):
        p = f"layer.{n}."
        a = p + "attention."
        put(layer.norm1.scale, f32(p + "norm1.weight"))
        put(layer.norm1.bias, f32(p + "norm1.bias"))
        put(layer.norm2.scale, f32(p + "norm2.weight"))
        put(layer.norm2.bias, f32(p + "norm2.bias"))
        put(layer.qkv.kernel, np.concatenate([f32(a + f"{x}_proj.weight").T for x in "qkv"], 1))
        put(layer.qkv.bias, np.concatenate([zeros(a + f"{x}_proj.bias", c) for x in "qkv"]))
        put(layer.o_proj.kernel, f32(a + "o_proj.weight").T)
        put(layer.o_proj.bias, zeros(a + "o_proj.bias", c))
        put(layer.mlp_in.kernel, np.concatenate([f32(p + f"mlp.{x}.weight").T for x in mlp_in], 1))
        put(layer.mlp_in.bias, np.concatenate([zeros(p + f"mlp.{x}.bias", i) for x in mlp_in]))
        put(layer.mlp_out.kernel, f32(p + "mlp.down_proj.weight").T)
        put(layer.mlp_out.bias, zeros(p + "mlp.down_proj.bias", c))
        put(layer.layer_scale1, f32(p + "layer_scale1.lambda1"))
        put(layer.layer_scale2, f32(p + "layer_scale2.lambda1"))
    return model


def read_safetensors(directory: str) -> dict[str, np.ndarray]:
    """All tensors of ``model.safetensors`` or its shards, as NumPy (bfloat16 → float32)."""
    from safetensors import SafetensorError, safe_open

    index = os.path.join(directory, _INDEX)
    if os.path.isfile(index):
        with open(index) as f:
            files = sorted(set(json.load(f)["weight_map"].values()))
    elif os.path.isfile(os.path.join(directory, _WEIGHTS)):
        files = [_WEIGHTS]
    else:
        found = sorted(os.listdir(directory))
        raise FileNotFoundError(
            f"no {_WEIGHTS} or {_INDEX} in {directory!r} (found {found}); save the model with "
            "transformers' save_pretrained (safetensors; .bin files are not read)"
        )
    state = {}
    for name in files:
        path = os.path.join(directory, name)
        if not os.path.isfile(path):
            raise FileNotFoundError(f"{index!r} lists shard {name!r}, which is missing")
        try:
            with safe_open(path, framework="np") as f:
                for key in f.keys():
                    if f.get_slice(key).get_dtype() == "BF16":
                        state[key] = _bf16(path, key)
                    else:
                        state[key] = f.get_tensor(key)
        except (OSError, ValueError, SafetensorError) as err:  # truncated or not a safetensors file
            raise ValueError(f"cannot read {path!r} as safetensors: {err}") from err
    return state


def _bf16(path: str, key: str) -> np.ndarray:
    """NumPy has no bfloat16: read that tensor through JAX and widen it to float32."""
    from safetensors import safe_open

    with safe_open(path, framework="flax") as f:
        return np.asarray(f.get_tensor(key).astype(jnp.float32))


_HUB_ID = re.compile(r"^[A-Za-z0-9][\w.-]*/[\w.-]+$")


def resolve(name_or_path: str, revision: str | None = None) -> str:
    """A local directory holding the checkpoint: ``name_or_path`` itself or a hub snapshot."""
    path = os.fspath(name_or_path)
    if os.path.isdir(path):
        return path
    if os.path.exists(path):
        raise FileNotFoundError(f"backbone {path!r} is a file; expected a checkpoint directory")
    if not _HUB_ID.match(path):
        raise FileNotFoundError(
            f"backbone {path!r} is neither a checkpoint directory nor a hub id "
            "('owner/name', e.g. facebook/dinov3-vitl16-pretrain-lvd1689m)"
        )
    from huggingface_hub import snapshot_download

    try:
        return snapshot_download(
            path, revision=revision, allow_patterns=["config.json", "*.safetensors", _INDEX]
        )
    except Exception as err:  # offline, gated, unknown repo: say which and how to fix
        raise OSError(
            f"backbone {path!r} is not a local directory and cannot be fetched from the "
            f"Hugging Face hub ({type(err).__name__}: {err}). DINOv3 repos are gated: accept "
            "the licence on the hub and log in (`hf auth login`), or pass a directory written "
            "by save_pretrained; with HF_HUB_OFFLINE=1 only cached snapshots load."
        ) from err


def from_pretrained(name_or_path: str, *, revision: str | None = None) -> DINOv3:
    """Load a DINOv3 ViT from a ``save_pretrained`` directory or a hub id.

    Raises:
        FileNotFoundError: no such directory, or no config.json / safetensors in it.
        OSError: a hub id that cannot be fetched (offline, gated, unknown).
        ValueError: an unsupported config or tensors that do not fit it (listed).
    """
    directory = resolve(name_or_path, revision)
    config_path = os.path.join(directory, "config.json")
    if not os.path.isfile(config_path):
        raise FileNotFoundError(f"no config.json in {directory!r}")
    with open(config_path) as f:
        try:
            raw = json.load(f)
        except json.JSONDecodeError as err:
            raise ValueError(f"{config_path!r} is not valid JSON: {err}") from err
    try:
        cfg = DINOv3Config.from_hf(raw)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{config_path!r}: {err}") from err
    state = read_safetensors(directory)
    try:
        return from_state_dict(state, cfg)
    except ValueError as err:
        raise ValueError(f"{directory!r}: {err}") from err

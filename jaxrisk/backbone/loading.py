"""Read transformers DINOv3 ViT checkpoints (config.json + safetensors) without torch.

A checkpoint is a directory written by ``save_pretrained`` (``config.json`` and either
``model.safetensors`` or shards listed in ``model.safetensors.index.json``) or a hub id,
fetched with ``huggingface_hub.snapshot_download`` (which honours ``HF_HUB_OFFLINE`` and
the local cache; DINOv3 repos are gated: accept the licence and log in first). This module
reads files into a config and named NumPy tensors; :mod:`jaxrisk.backbone.weights` puts
them into a module (:meth:`jaxrisk.backbone.DINOv3.from_pretrained` does both).
"""

import json
import os
import re

import jax.numpy as jnp
import numpy as np

from jaxrisk.backbone.config import DINOv3Config

_WEIGHTS = "model.safetensors"
_INDEX = "model.safetensors.index.json"


def read_safetensors(directory: str) -> dict[str, np.ndarray]:
    """All tensors of ``model.safetensors`` or its shards, as NumPy (bfloat16 → float32)."""
    from safetensors import SafetensorError, safe_open

    index = os.path.join(directory, _INDEX)
    if os.path.isfile(index):
        doc = _json_file(index)
        weight_map = doc.get("weight_map") if isinstance(doc, dict) else None
        if not isinstance(weight_map, dict) or not all(
            isinstance(v, str) and os.path.basename(v) == v for v in weight_map.values()
        ):
            raise ValueError(f"{index!r}: expected a 'weight_map' of tensor name → shard file name")
        files = sorted(set(weight_map.values()))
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


def _json_file(path: str):
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except ValueError as err:  # not UTF-8, or not JSON
        raise ValueError(f"{path!r} is not a UTF-8 JSON file: {err}") from err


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


def read_config(directory: str) -> DINOv3Config:
    """The :class:`DINOv3Config` of a checkpoint directory's ``config.json``."""
    config_path = os.path.join(directory, "config.json")
    if not os.path.isfile(config_path):
        raise FileNotFoundError(f"no config.json in {directory!r}")
    raw = _json_file(config_path)
    if not isinstance(raw, dict):
        raise ValueError(f"{config_path!r}: expected a JSON object, got {type(raw).__name__}")
    try:
        return DINOv3Config.from_hf(raw)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{config_path!r}: {err}") from err


def read_checkpoint(
    name_or_path: str, revision: str | None = None
) -> tuple[DINOv3Config, dict[str, np.ndarray], str]:
    """``(config, tensors by transformers name, local directory)`` of a checkpoint.

    Raises:
        FileNotFoundError: no such directory, or no config.json / safetensors in it.
        OSError: a hub id that cannot be fetched (offline, gated, unknown).
        ValueError: an unsupported config, invalid JSON, unreadable safetensors.
    """
    directory = resolve(name_or_path, revision)
    config = read_config(directory)
    return config, read_safetensors(directory), directory


def random_checkpoint(directory: str, config: DINOv3Config, seed: int = 0) -> str:
    """Write a checkpoint of random weights in ``save_pretrained``'s layout (``config.json``
    and ``model.safetensors``, transformers' names) — for tests and benchmarks that must
    not download; LayerNorm and LayerScale weights near 1, the rest small Gaussians."""
    from safetensors.numpy import save_file

    from jaxrisk.backbone.weights import expected_shapes
    from jaxrisk.writers.atomic import atomic_directory

    rng = np.random.default_rng(seed)
    state = {}
    for name, shape in expected_shapes(config).items():
        x = rng.normal(0.0, 0.02 if "token" in name else 0.3 / np.sqrt(shape[-1]), shape)
        if name.endswith(("norm1.weight", "norm2.weight", "norm.weight", "lambda1")):
            x += 1.0
        state[name] = x.astype(np.float32)
    with atomic_directory(directory, marker="config.json", what="checkpoint") as tmp:
        save_file(state, os.path.join(tmp, _WEIGHTS))
        with open(os.path.join(tmp, "config.json"), "w") as f:
            json.dump(dict(config.to_hf(), model_type="dinov3_vit"), f, indent=1)
    return directory

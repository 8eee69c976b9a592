"""transformers-named DINOv3 tensors → the parameters of a :class:`~jaxrisk.backbone.DINOv3`.

Names are transformers' ``DINOv3ViTModel`` ones, in either spelling transformers uses
(``layer.N.`` as on the hub, ``model.layer.N.`` in memory), optionally under a ``model.``
prefix of a task model. ``embeddings.mask_token`` (pre-training only) is accepted and
ignored. Q/K/V and gate/up are stored side by side in the fused matrices of the module.
"""

import re
from collections.abc import Mapping

import jax.numpy as jnp
import numpy as np

from jaxrisk.backbone.config import DINOv3Config
from jaxrisk.storage.keys import mismatch_report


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


def check_state(state: Mapping[str, np.ndarray], cfg: DINOv3Config) -> None:
    """Raise a ValueError listing missing, unexpected and mis-shaped tensors, if any."""
    expected = expected_shapes(cfg)
    if cfg.num_register_tokens == 0 and "embeddings.register_tokens" not in state:
        expected.pop("embeddings.register_tokens")
    if "embeddings.mask_token" not in state:
        expected.pop("embeddings.mask_token")
    report = mismatch_report(expected, {k: tuple(v.shape) for k, v in state.items()})
    if report:
        raise ValueError(
            f"checkpoint does not fit its config (hidden_size={cfg.hidden_size}, "
            f"layers={cfg.num_hidden_layers}, heads={cfg.num_attention_heads}, "
            f"registers={cfg.num_register_tokens}, gated_mlp={cfg.use_gated_mlp}): {report}"
        )


def load_state(model, state: Mapping[str, np.ndarray], cfg: DINOv3Config) -> None:
    """Write transformers-named tensors into ``model`` (a DINOv3 of ``cfg``), in place.

    Raises:
        ValueError: listing every missing, unexpected and wrongly shaped tensor.
    """
    state = canonical_names(state)
    check_state(state, cfg)
    f32 = lambda k: np.asarray(state[k], np.float32)  # noqa: E731
    zeros = lambda k, n: f32(k) if k in state else np.zeros((n,), np.float32)  # noqa: E731
    c, i = cfg.hidden_size, cfg.intermediate_size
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

"""Import (and export) the original authors' PyTorch ``RiskField`` checkpoints.

The original file is a ``torch.save``d dict ``{"model": state_dict, "cfg": ..., "epoch",
"K", ...}`` with the state-dict names of :mod:`jaxrisk.core.likelihood`. Sizes are inferred from the
tensors; the head count and the maximum distance D cannot be, and are read from ``cfg``
when present (else 8 heads and D = 0.5 m, the original training's values) or given.
torch is needed only here.
"""

import numbers
import os
import re
from collections.abc import Mapping

import jax.numpy as jnp
import numpy as np
from flax import nnx

from jaxrisk.core.likelihood import RiskField, RiskFieldConfig
from jaxrisk.storage.keys import mismatch_report

_HEAD_KEYS = ("heads", "num_heads", "n_heads", "nhead", "n_head")
_DISTANCE_KEYS = ("max_distance", "max_dist", "dmax", "D", "max_d")

# original name → (path in RiskField, is a Linear weight that needs transposing)
_LAYER_PARTS = {
    "norm.weight": ("norm", "scale"),
    "norm.bias": ("norm", "bias"),
    "ff_norm.weight": ("ff_norm", "scale"),
    "ff_norm.bias": ("ff_norm", "bias"),
    **{
        f"{o}.{p}": (o.lower(), {"weight": "kernel", "bias": "bias"}[p])
        for o in ("Wq", "Wk", "Wv", "Wo")
        for p in ("weight", "bias")
    },
    **{
        f"{o}.{p}": (o, {"weight": "kernel", "bias": "bias"}[p])
        for o in ("ff1", "ff2")
        for p in ("weight", "bias")
    },
}
_TOP_PARTS = {
    "input_proj.weight": ("input_proj", "kernel"),
    "input_proj.bias": ("input_proj", "bias"),
    "mlp.0.weight": ("mlp_in", "kernel"),
    "mlp.0.bias": ("mlp_in", "bias"),
    "mlp.1.weight": ("mlp_norm", "scale"),
    "mlp.1.bias": ("mlp_norm", "bias"),
    "mlp.3.weight": ("mlp_out", "kernel"),
    "mlp.3.bias": ("mlp_out", "bias"),
}


def _name_map(layers: int) -> dict[str, tuple]:
    names = {k: (None, *v) for k, v in _TOP_PARTS.items()}
    for i in range(layers):
        names.update({f"attn_layers.{i}.{k}": (i, *v) for k, v in _LAYER_PARTS.items()})
    return names


def _cfg_value(cfg, keys, default):
    if isinstance(cfg, Mapping):
        for key in keys:
            if key in cfg:
                return cfg[key]
        for value in cfg.values():  # nested configs, e.g. cfg["model"]["heads"]
            if isinstance(value, Mapping):
                found = _cfg_value(value, keys, None)
                if found is not None:
                    return found
    return default


def config_from_state_dict(
    state_dict: Mapping[str, np.ndarray], *, heads: int = 8, max_distance: float = 0.5
) -> RiskFieldConfig:
    """Infer a :class:`RiskFieldConfig` from original state-dict tensor shapes."""
    for key in ("attn_layers.0.Wq.weight", "input_proj.weight", "mlp.0.weight", "mlp.3.weight"):
        if key not in state_dict:
            raise ValueError(f"not an original RiskField state dict: missing key {key!r}")
    layer_ids = {int(m.group(1)) for k in state_dict if (m := re.match(r"attn_layers\.(\d+)\.", k))}
    if isinstance(heads, bool) or not isinstance(heads, numbers.Integral):
        raise ValueError(f"heads must be a positive integer, got {heads!r}")
    if isinstance(max_distance, bool) or not isinstance(max_distance, numbers.Real):
        raise ValueError(f"max_distance must be a number of metres, got {max_distance!r}")
    return RiskFieldConfig(
        features=int(state_dict["attn_layers.0.Wq.weight"].shape[0]),
        heads=int(heads),
        layers=max(layer_ids) + 1,
        projection=int(state_dict["input_proj.weight"].shape[0]),
        hidden=int(state_dict["mlp.0.weight"].shape[0]),
        controls=int(state_dict["mlp.3.weight"].shape[0]),
        max_distance=float(max_distance),
    )


def _target(model: RiskField, layer, module: str, leaf: str):
    owner = model if layer is None else model.blocks[layer]
    return getattr(getattr(owner, module), leaf)


def riskfield_from_state_dict(
    state_dict: Mapping[str, np.ndarray], cfg: RiskFieldConfig
) -> RiskField:
    """Build a :class:`RiskField` holding the weights of an original state dict.

    Raises:
        ValueError: listing every missing, unexpected and wrongly shaped tensor.
    """
    model = nnx.eval_shape(lambda: RiskField(cfg, rngs=nnx.Rngs(0)))
    names = _name_map(cfg.layers)
    expected = {}
    for key, (layer, module, leaf) in names.items():
        shape = _target(model, layer, module, leaf).get_value().shape
        expected[key] = shape[::-1] if leaf == "kernel" else shape  # PyTorch Linear: (out, in)
    report = mismatch_report(
        expected, {k: tuple(np.shape(v)) for k, v in state_dict.items()}, noun="keys", limit=50
    )
    if report:
        raise ValueError(f"state dict does not fit RiskField({cfg}): {report}")
    kinds = {k: np.asarray(state_dict[k]).dtype for k in names}
    wrong = {k: str(d) for k, d in kinds.items() if not np.issubdtype(d, np.floating)}
    if wrong:
        raise ValueError(f"weights must be real floating point, got {wrong}")
    broken = [k for k in names if not np.all(np.isfinite(state_dict[k]))]
    if broken:
        raise ValueError(f"weights hold NaN or inf: {broken}")
    for key, (layer, module, leaf) in names.items():
        value = np.asarray(state_dict[key], np.float32)
        value = value.T if leaf == "kernel" else value
        _target(model, layer, module, leaf).set_value(jnp.asarray(value))
    return model


def riskfield_to_state_dict(model: RiskField) -> dict[str, np.ndarray]:
    """The original state-dict names and layouts of ``model``'s weights (float32 NumPy)."""
    out = {}
    for key, (layer, module, leaf) in _name_map(model.cfg.layers).items():
        value = np.asarray(_target(model, layer, module, leaf)[...], np.float32)
        out[key] = value.T.copy() if leaf == "kernel" else value
    return out


def load_original_checkpoint(
    path: str | os.PathLike,
    *,
    heads: int | None = None,
    max_distance: float | None = None,
) -> RiskField:
    """Load an original ``torch.save``d RiskField checkpoint as a :class:`RiskField`.

    Read with ``torch.load(weights_only=True)``: nothing but tensors and plain containers
    is unpickled.

    Args:
        path: the ``.pt``/``.pth`` file.
        heads: attention heads; default from ``cfg`` in the file, else 8.
        max_distance: D in metres; default from ``cfg`` in the file, else 0.5.

    Raises:
        FileNotFoundError: no such file.
        ValueError: the file cannot be read, is not an original checkpoint, or its tensors
            do not fit (the message lists the keys and shapes).
    """
    import torch  # torch is only needed to read the original format

    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no checkpoint file at {path!r}")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # truncated, corrupt, or holds arbitrary pickled objects
        raise ValueError(f"cannot read {path!r} as a weights-only torch checkpoint: {err}") from err
    if isinstance(ckpt, Mapping) and "model" in ckpt:
        state_dict, cfg = ckpt["model"], ckpt.get("cfg")
    elif isinstance(ckpt, Mapping) and "input_proj.weight" in ckpt:
        state_dict, cfg = ckpt, None  # a bare state dict
    else:
        keys = sorted(ckpt) if isinstance(ckpt, Mapping) else type(ckpt).__name__
        raise ValueError(f"{path!r} is not an original RiskField checkpoint (found {keys})")
    arrays = {}
    for key, value in state_dict.items():
        if not isinstance(value, torch.Tensor):
            raise ValueError(f"{path!r}: state dict entry {key!r} is not a tensor")
        if not value.dtype.is_floating_point:  # integer, bool or complex: not weights
            raise ValueError(f"{path!r}: tensor {key!r} is {value.dtype}, expected floating point")
        arrays[key] = value.detach().to(torch.float32).numpy()
    heads = heads if heads is not None else _cfg_value(cfg, _HEAD_KEYS, 8)
    max_distance = (
        max_distance if max_distance is not None else _cfg_value(cfg, _DISTANCE_KEYS, 0.5)
    )
    try:
        config = config_from_state_dict(arrays, heads=heads, max_distance=max_distance)
        return riskfield_from_state_dict(arrays, config)
    except ValueError as err:
        raise ValueError(f"{path!r}: {err}") from err

"""Copying weights between the JAX RiskField and the PyTorch reference module."""

import torch

from jaxrisk.interop import riskfield_to_state_dict
from jaxrisk.likelihood import RiskFieldConfig
from jaxrisk.torch_reference import TorchRiskField


def torch_twin(model, dtype=torch.float32) -> TorchRiskField:
    """A TorchRiskField (eval mode) holding ``model``'s weights."""
    cfg: RiskFieldConfig = model.cfg
    twin = TorchRiskField(
        features=cfg.features,
        heads=cfg.heads,
        layers=cfg.layers,
        projection=cfg.projection,
        hidden=cfg.hidden,
        controls=cfg.controls,
        dropout=cfg.dropout,
        double_residual=cfg.double_residual,
        ln_eps=cfg.ln_eps,
    )
    twin.load_state_dict({k: torch.tensor(v) for k, v in riskfield_to_state_dict(model).items()})
    return twin.to(dtype).eval()

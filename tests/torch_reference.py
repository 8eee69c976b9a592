"""A PyTorch module of the original "RiskField" architecture, written from its description.

Used by the tests (parity of :class:`jaxrisk.core.likelihood.RiskField`), by the benchmark
(the PyTorch baseline) and to write checkpoints in the original format. Its parameter
names are the original state-dict names. Needs torch (the ``test`` extra); the library
itself never imports it.
"""

import torch
from torch import nn

from jaxrisk.storage.interop import riskfield_to_state_dict


def twin_of(model, dtype=torch.float32) -> "TorchRiskField":
    """A TorchRiskField (eval mode) holding the weights of a JAX ``RiskField``."""

    cfg = model.cfg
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


class _Block(nn.Module):
    def __init__(self, c: int, heads: int, dropout: float, eps: float):
        super().__init__()
        self.heads = heads
        self.norm = nn.LayerNorm(c, eps=eps)
        self.Wq, self.Wk, self.Wv, self.Wo = (nn.Linear(c, c) for _ in range(4))
        self.ff_norm = nn.LayerNorm(c, eps=eps)
        self.ff1 = nn.Linear(c, c)
        self.ff2 = nn.Linear(c, c)
        self.drop = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, s, c = x.shape
        dh = c // self.heads
        a = self.norm(x)
        split = lambda t: t.view(b, s, self.heads, dh).transpose(1, 2)  # noqa: E731
        q, k, v = split(self.Wq(a)), split(self.Wk(a)), split(self.Wv(a))
        w = torch.softmax(q @ k.transpose(-1, -2) / dh**0.5, dim=-1)
        o = (self.drop(w) @ v).transpose(1, 2).reshape(b, s, c)
        y = x + self.drop(self.Wo(o))
        f = self.drop(nn.functional.gelu(self.ff1(self.ff_norm(y))))
        return y + self.drop(self.ff2(f))


class TorchRiskField(nn.Module):
    """The original architecture: ``forward(held[B, c], scene[B, c]) -> ctrl[B, n]``."""

    def __init__(
        self,
        features: int = 1024,
        heads: int = 8,
        layers: int = 2,
        projection: int = 256,
        hidden: int = 512,
        controls: int = 10,
        dropout: float = 0.1,
        double_residual: bool = True,
        ln_eps: float = 1e-5,
    ):
        super().__init__()
        self.double_residual = double_residual
        self.attn_layers = nn.ModuleList(
            _Block(features, heads, dropout, ln_eps) for _ in range(layers)
        )
        self.input_proj = nn.Linear(features, projection)
        self.mlp = nn.Sequential(
            nn.Linear(2 * projection, hidden),
            nn.LayerNorm(hidden, eps=ln_eps),
            nn.ReLU(),
            nn.Linear(hidden, controls),
        )

    def forward(self, held: torch.Tensor, scene: torch.Tensor) -> torch.Tensor:
        x = torch.stack([held, scene], dim=1)
        for block in self.attn_layers:
            x = block(x) + x if self.double_residual else block(x)
        p = self.input_proj(x)
        z = 0.5 * (
            self.mlp(torch.cat([p[:, 0], p[:, 1]], -1))
            + self.mlp(torch.cat([p[:, 1], p[:, 0]], -1))
        )
        cum = torch.cumsum(nn.functional.softplus(z), -1)
        return cum / (1 + cum[:, -1:])

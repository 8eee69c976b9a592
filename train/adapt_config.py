"""The settings of ``jaxrisk adapt`` (light: the command's parser reads its defaults)."""

import math
import numbers
from dataclasses import dataclass


@dataclass(frozen=True)
class AdaptConfig:
    """How the likelihood adapts (saved in the adapted bundle's training record).

    Attributes:
        epochs: passes over the new rows.
        batch_size: rows per step (new and replayed together).
        learning_rate: Adam's peak rate (cosine decay over the run).
        anchor: L2-SP strength towards the bundle's weights (0: none).
        replay: replayed rows per new row in every epoch (0: none).
        clip_norm: global gradient norm clip.
        dropout: train with the network's dropout (False: deterministic updates, a
            faster compilation; measured as good, docs/adaptation.md).
        seed: dropout, replay draws and order.
    """

    epochs: int = 200
    batch_size: int = 256
    learning_rate: float = 1e-3
    anchor: float = 1e-3
    replay: float = 1.0
    clip_norm: float = 1.0
    dropout: bool = False
    seed: int = 0

    def __post_init__(self):
        for name, low, kind in (
            ("epochs", 1, int),
            ("batch_size", 1, int),
            ("learning_rate", 0, float),
            ("anchor", 0, float),
            ("replay", 0, float),
            ("clip_norm", 0, float),
        ):
            value = getattr(self, name)
            ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
            ok = ok and math.isfinite(value) and (value >= low if kind is int else value >= 0)
            if kind is int:
                ok = ok and isinstance(value, numbers.Integral)
            if name in ("learning_rate", "clip_norm"):
                ok = ok and value > 0
            if not ok:
                want = f"an integer ≥ {low}" if kind is int else "a finite number ≥ 0"
                if name in ("learning_rate", "clip_norm"):
                    want = "a finite number > 0"
                raise ValueError(f"AdaptConfig.{name} must be {want}, got {value!r}")
        if not isinstance(self.dropout, bool):
            raise ValueError(f"AdaptConfig.dropout must be True or False, got {self.dropout!r}")

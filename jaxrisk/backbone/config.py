"""DINOv3 ViT configuration: the fields of transformers' ``DINOv3ViTConfig`` that shape eval.

Field names are transformers' own, so a ``config.json`` written by ``save_pretrained`` maps
one to one. Training-only options (``pos_embed_shift/jitter/rescale``, ``drop_path_rate``,
``attention_dropout``) do not change the eval-mode forward pass and are ignored; options
this implementation cannot honour raise a ``ValueError`` naming them.
"""

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass

# transformers' ACT2FN names we implement exactly (erf GELU, tanh GELU, SiLU, ReLU).
ACTIVATIONS = ("gelu", "gelu_pytorch_tanh", "gelu_new", "silu", "swish", "relu")


@dataclass(frozen=True)
class DINOv3Config:
    """Sizes and options of a DINOv3 ViT (eval mode).

    Attributes:
        patch_size: ``(ph, pw)`` pixels per patch (an int in ``config.json`` means square).
        hidden_size: c, the token width.
        intermediate_size: MLP hidden width.
        num_hidden_layers: transformer layers.
        num_attention_heads: heads; ``hidden_size / heads`` must be a multiple of 4 (2-D RoPE).
        hidden_act: MLP activation (``gelu`` = exact erf GELU; ``silu`` for SwiGLU models).
        layer_norm_eps: ε of every LayerNorm, the final one included.
        rope_theta: RoPE base period.
        num_channels: image channels.
        query_bias, key_bias, value_bias, proj_bias, mlp_bias: which projections have biases.
        layerscale_value: LayerScale initial value (random init only; checkpoints store λ).
        use_gated_mlp: SwiGLU-style MLP ``down(act(gate(x)) · up(x))`` instead of
            ``down(act(up(x)))``.
        num_register_tokens: register tokens after CLS.
    """

    patch_size: tuple[int, int] = (16, 16)
    hidden_size: int = 384
    intermediate_size: int = 1536
    num_hidden_layers: int = 12
    num_attention_heads: int = 6
    hidden_act: str = "gelu"
    layer_norm_eps: float = 1e-5
    rope_theta: float = 100.0
    num_channels: int = 3
    query_bias: bool = True
    key_bias: bool = False
    value_bias: bool = True
    proj_bias: bool = True
    mlp_bias: bool = True
    layerscale_value: float = 1.0
    use_gated_mlp: bool = False
    num_register_tokens: int = 0

    def __post_init__(self):
        patch = self.patch_size
        if isinstance(patch, int):
            patch = (patch, patch)
        patch = tuple(patch)
        if len(patch) != 2 or not all(isinstance(p, int) and p >= 1 for p in patch):
            raise ValueError(
                f"DINOv3Config.patch_size must be an int or two positive ints, got "
                f"{self.patch_size!r}"
            )
        object.__setattr__(self, "patch_size", patch)
        for name in ("hidden_size", "intermediate_size", "num_hidden_layers"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"DINOv3Config.{name} must be a positive int, got {value!r}")
        for name in ("num_attention_heads", "num_channels"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"DINOv3Config.{name} must be a positive int, got {value!r}")
        if not isinstance(self.num_register_tokens, int) or self.num_register_tokens < 0:
            raise ValueError(
                f"DINOv3Config.num_register_tokens must be an int ≥ 0, got "
                f"{self.num_register_tokens!r}"
            )
        if self.hidden_size % self.num_attention_heads:
            raise ValueError(
                f"DINOv3Config.hidden_size ({self.hidden_size}) must be divisible by "
                f"num_attention_heads ({self.num_attention_heads})"
            )
        if self.head_dim % 4:
            raise ValueError(
                f"DINOv3Config: head dim hidden_size / num_attention_heads = {self.head_dim} "
                "must be a multiple of 4 (2-D RoPE splits it into y and x halves of sin/cos)"
            )
        if self.hidden_act not in ACTIVATIONS:
            raise ValueError(
                f"DINOv3Config.hidden_act {self.hidden_act!r} is not supported; "
                f"expected one of {ACTIVATIONS}"
            )
        if not self.layer_norm_eps > 0:
            raise ValueError(f"DINOv3Config.layer_norm_eps must be > 0, got {self.layer_norm_eps}")
        if not self.rope_theta > 0:
            raise ValueError(f"DINOv3Config.rope_theta must be > 0, got {self.rope_theta}")

    @property
    def head_dim(self) -> int:
        return self.hidden_size // self.num_attention_heads

    @property
    def prefix_tokens(self) -> int:
        """CLS + registers: tokens before the patch tokens."""
        return 1 + self.num_register_tokens

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_hf(cls, d: Mapping) -> "DINOv3Config":
        """From a transformers ``config.json`` dict (``model_type`` ``dinov3_vit``).

        Raises:
            ValueError: another model type, or an option this implementation does not support.
        """
        model_type = d.get("model_type")
        if model_type != "dinov3_vit":
            raise ValueError(
                f"config.json has model_type {model_type!r}; only 'dinov3_vit' (DINOv3 ViT) "
                "is supported (ConvNeXt variants are not)"
            )
        known = {f.name for f in dataclasses.fields(cls)}
        kwargs = {k: d[k] for k in known if k in d}
        if isinstance(kwargs.get("patch_size"), list):
            kwargs["patch_size"] = tuple(kwargs["patch_size"])
        return cls(**kwargs)

    def to_hf(self) -> dict:
        """The matching transformers ``DINOv3ViTConfig`` keyword arguments."""
        d = self.to_dict()
        ph, pw = self.patch_size
        d["patch_size"] = ph if ph == pw else [ph, pw]
        return d

    @classmethod
    def vits16(cls) -> "DINOv3Config":
        """ViT-S/16 sizes (``facebook/dinov3-vits16-pretrain-lvd1689m``): c = 384, 12 layers."""
        return cls(
            hidden_size=384,
            intermediate_size=1536,
            num_hidden_layers=12,
            num_attention_heads=6,
            num_register_tokens=4,
            layerscale_value=1e-5,
        )

    @classmethod
    def vitl16(cls) -> "DINOv3Config":
        """ViT-L/16 sizes (``facebook/dinov3-vitl16-pretrain-lvd1689m``, the original's)."""
        return cls(
            hidden_size=1024,
            intermediate_size=4096,
            num_hidden_layers=24,
            num_attention_heads=16,
            num_register_tokens=4,
            layerscale_value=1e-5,
        )

    @classmethod
    def tiny(cls, **overrides) -> "DINOv3Config":
        """A few-thousand-parameter ViT for tests: c = 32, 2 layers, patch 8."""
        base = dict(
            patch_size=(8, 8),
            hidden_size=32,
            intermediate_size=48,
            num_hidden_layers=2,
            num_attention_heads=2,
            num_register_tokens=2,
        )
        return cls(**{**base, **overrides})

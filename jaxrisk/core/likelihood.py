"""The likelihood network ``RiskField``: two feature vectors → Bézier control values.

The architecture follows the original authors' PyTorch module exactly: the
held-object and scene features are a sequence of two tokens through pre-LayerNorm blocks
with a square FFN, each block's input added once more after the block, a c → p projection
per token, and a head MLP applied to [p₀, p₁] and [p₁, p₀] and averaged, so
``model(a, b) == model(b, a)`` exactly. The output is made strictly increasing in (0, 1):
ctrl = cumsum(softplus(z)) / (1 + Σ softplus(z)).

Inference (``pairs``, ``cross``, calling) runs :mod:`jaxrisk.core.inference` on weights
prepared once; training (``pairs(..., rngs=...)``) the plain composition of the blocks with
dropout.
"""

import dataclasses
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx

from jaxrisk.core import inference
from jaxrisk.core.inference import RiskFieldWeights, monotone
from jaxrisk.core.modes import MatmulDtype
from jaxrisk.core.nn import dense, gelu, layer_norm


@dataclass(frozen=True)
class RiskFieldConfig:
    """Sizes of a :class:`RiskField` and the distance scale its curves live on.

    Attributes:
        features: c, the width of both input vectors and of every block.
        heads: attention heads (c must be divisible by it).
        layers: transformer blocks.
        projection: p, the per-token projection width before the head.
        hidden: width of the head MLP's hidden layer (input is 2·p).
        controls: n, Bézier control values.
        dropout: dropout rate used in training only.
        double_residual: the original's x_{l+1} = Block(x_l) + x_l quirk.
        max_distance: D in metres; t = d / D on the Bézier curve.
        ln_eps: LayerNorm epsilon (PyTorch's default 1e-5).
    """

    features: int = 1024
    heads: int = 8
    layers: int = 2
    projection: int = 256
    hidden: int = 512
    controls: int = 10
    dropout: float = 0.1
    double_residual: bool = True
    max_distance: float = 0.5
    ln_eps: float = 1e-5

    def __post_init__(self):
        for name in ("features", "heads", "layers", "projection", "hidden", "controls"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"RiskFieldConfig.{name} must be a positive int, got {value!r}")
        if self.features % self.heads:
            raise ValueError(
                f"RiskFieldConfig.features ({self.features}) must be divisible by heads "
                f"({self.heads})"
            )
        if self.controls < 2:
            raise ValueError(f"RiskFieldConfig.controls must be ≥ 2, got {self.controls}")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"RiskFieldConfig.dropout must be in [0, 1), got {self.dropout}")
        if not self.max_distance > 0:
            raise ValueError(
                f"RiskFieldConfig.max_distance must be > 0 metres, got {self.max_distance}"
            )
        if not self.ln_eps > 0:
            raise ValueError(f"RiskFieldConfig.ln_eps must be > 0, got {self.ln_eps}")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "RiskFieldConfig":
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown RiskFieldConfig keys {sorted(unknown)}")
        return cls(**d)

    @classmethod
    def paper(cls) -> "RiskFieldConfig":
        """The original ViT-L/16 model: c = 1024, 13,134,602 parameters."""
        return cls()

    @classmethod
    def small(cls, features: int = 384) -> "RiskFieldConfig":
        """A ViT-S/16-width model for fast planners."""
        return cls(features=features, heads=6, projection=128, hidden=256)

    @classmethod
    def tiny(cls, features: int = 32) -> "RiskFieldConfig":
        """A model for tests: a few thousand parameters."""
        return cls(features=features, heads=4, projection=16, hidden=32)


class Block(nnx.Module):
    """Pre-LayerNorm attention block with a square FFN over the two tokens."""

    def __init__(self, cfg: RiskFieldConfig, *, rngs: nnx.Rngs):
        c = cfg.features
        self.heads = cfg.heads
        self.norm = layer_norm(c, cfg.ln_eps, rngs)
        self.wq = nnx.Linear(c, c, rngs=rngs)
        self.wk = nnx.Linear(c, c, rngs=rngs)
        self.wv = nnx.Linear(c, c, rngs=rngs)
        self.wo = nnx.Linear(c, c, rngs=rngs)
        self.ff_norm = layer_norm(c, cfg.ln_eps, rngs)
        self.ff1 = nnx.Linear(c, c, rngs=rngs)
        self.ff2 = nnx.Linear(c, c, rngs=rngs)
        self.drop = nnx.Dropout(cfg.dropout)

    def _dropout(self, x, rngs):
        return x if rngs is None else self.drop(x, rngs=rngs)

    def qkv(self, x, *, matmul_dtype: MatmulDtype = "float32"):
        """Q, K, V of LN₁(x): three ``[..., heads, c / heads]`` arrays."""
        a = self.norm(x)
        shape = (*x.shape[:-1], self.heads, x.shape[-1] // self.heads)
        return tuple(dense(a, w, matmul_dtype).reshape(shape) for w in (self.wq, self.wk, self.wv))

    def attention(self, x0, x1, *, matmul_dtype: MatmulDtype = "float32", rngs=None):
        """y = x + Wo·MHA(LN₁(x)) for tokens ``x0[B, c]``, ``x1[B, c]``, dropout on the
        attention weights as the original's (training; inference is
        :func:`jaxrisk.core.inference.pairs`)."""
        c = x1.shape[-1]
        q0, k0, v0 = self.qkv(x0, matmul_dtype=matmul_dtype)
        q1, k1, v1 = self.qkv(x1, matmul_dtype=matmul_dtype)
        scale = (c // self.heads) ** -0.5

        def attend(q):
            # Softmax over two keys is a sigmoid of the score difference.
            s0 = jnp.sum(q * k0, axis=-1) * scale
            s1 = jnp.sum(q * k1, axis=-1) * scale
            w0 = self._dropout(jax.nn.sigmoid(s0 - s1)[..., None], rngs)
            w1 = self._dropout(jax.nn.sigmoid(s1 - s0)[..., None], rngs)
            return (w0 * v0 + w1 * v1).reshape(-1, c)

        return [
            x + self._dropout(dense(attend(q), self.wo, matmul_dtype), rngs)
            for x, q in ((x0, q0), (x1, q1))
        ]

    def __call__(self, x0, x1, *, matmul_dtype: MatmulDtype = "float32", rngs=None):
        """One block: z = y + W₂·GELU(W₁·LN₂(y)); returns ``[B, c]`` for each token."""
        out = []
        for y in self.attention(x0, x1, matmul_dtype=matmul_dtype, rngs=rngs):
            f = self._dropout(gelu(dense(self.ff_norm(y), self.ff1, matmul_dtype)), rngs)
            out.append(y + self._dropout(dense(f, self.ff2, matmul_dtype), rngs))
        return out


class RiskField(nnx.Module):
    """Likelihood network: ``model(held[..., c], scene[..., c]) -> ctrl[..., n]``.

    Attributes:
        cfg: the :class:`RiskFieldConfig` this module was built from (static).
    """

    def __init__(self, cfg: RiskFieldConfig, *, rngs: nnx.Rngs):
        self.cfg = cfg
        self.blocks = nnx.List([Block(cfg, rngs=rngs) for _ in range(cfg.layers)])
        self.input_proj = nnx.Linear(cfg.features, cfg.projection, rngs=rngs)
        self.mlp_in = nnx.Linear(2 * cfg.projection, cfg.hidden, rngs=rngs)
        self.mlp_norm = layer_norm(cfg.hidden, cfg.ln_eps, rngs)
        self.mlp_out = nnx.Linear(cfg.hidden, cfg.controls, rngs=rngs)

    def pairs(
        self,
        held: jax.Array,
        scene: jax.Array,
        *,
        matmul_dtype: MatmulDtype = "float32",
        rngs: nnx.Rngs | None = None,
        weights: RiskFieldWeights | None = None,
    ) -> jax.Array:
        """Control values for ``held[B0, c]`` (B0 = 1 shares one held token) × ``scene[B, c]``.

        Args:
            held: ``[1, c]`` or ``[B, c]`` held-object features.
            scene: ``[B, c]`` scene features.
            matmul_dtype: ``float32`` or ``bfloat16`` matmul inputs (fast, approximate);
                accumulation, LayerNorm and softmax stay float32.
            rngs: dropout keys for training; ``None`` is inference (no dropout).
            weights: :meth:`inference_weights`, prepared once by callers that call this
                repeatedly (the scorer's chunk loop); prepared here when ``None``.

        Returns:
            ``[B, n]`` strictly increasing control values in (0, 1).
        """
        if rngs is None:
            return inference.pairs(self._weights(weights, matmul_dtype), held, scene)
        return self._train_pairs(held, scene, matmul_dtype=matmul_dtype, rngs=rngs)

    def cross(
        self,
        held: jax.Array,
        scene: jax.Array,
        *,
        matmul_dtype: MatmulDtype = "float32",
        weights: RiskFieldWeights | None = None,
    ) -> jax.Array:
        """Inference on all m × B pairs of ``held[m, c]`` and ``scene[B, c]`` → ``[m, B, n]``.

        The first block's LayerNorm and Q/K/V are computed once per held object and once
        per scene cell, not once per pair (exact).
        """
        return inference.cross(self._weights(weights, matmul_dtype), held, scene)

    def inference_weights(self, matmul_dtype: MatmulDtype = "float32") -> RiskFieldWeights:
        """This network's weights prepared for inference (kernels cast, W₂ folded): once per
        program, then passed as ``weights=`` to :meth:`pairs`/:meth:`cross`."""
        return inference.inference_weights(self, matmul_dtype)

    def _weights(self, weights, matmul_dtype):
        if weights is None:
            return self.inference_weights(matmul_dtype)
        if weights.cfg != self.cfg:
            raise ValueError(
                f"weights were prepared from a network with {weights.cfg}, this one has {self.cfg}"
            )
        if weights.matmul_dtype != matmul_dtype:
            raise ValueError(
                f"weights were prepared for matmul_dtype={weights.matmul_dtype!r}, "
                f"got matmul_dtype={matmul_dtype!r}"
            )
        return weights

    def _train_pairs(self, held, scene, *, matmul_dtype, rngs):
        """The plain composition of the blocks, with dropout everywhere (training)."""
        x0, x1 = held.astype(jnp.float32), scene.astype(jnp.float32)
        for block in self.blocks:
            y0, y1 = block(x0, x1, matmul_dtype=matmul_dtype, rngs=rngs)
            if self.cfg.double_residual:
                y0, y1 = y0 + x0, y1 + x1
            x0, x1 = y0, y1
        p0, p1 = (dense(x, self.input_proj, matmul_dtype) for x in (x0, x1))

        def head(a, b):
            z = dense(jnp.concatenate([a, b], axis=-1), self.mlp_in, matmul_dtype)
            return dense(jax.nn.relu(self.mlp_norm(z)), self.mlp_out, matmul_dtype)

        return monotone(0.5 * (head(p0, p1) + head(p1, p0)))

    def __call__(self, held: jax.Array, scene: jax.Array, **kwargs) -> jax.Array:
        """Control values for broadcastable ``held[..., c]`` and ``scene[..., c]``."""
        batch = jnp.broadcast_shapes(held.shape[:-1], scene.shape[:-1])
        c = self.cfg.features
        flat = lambda x: jnp.broadcast_to(x, (*batch, c)).reshape(-1, c)  # noqa: E731
        a, b = flat(held), flat(scene)
        # The network is symmetric in exact arithmetic; feeding each pair in a canonical,
        # content-defined order makes model(a, b) == model(b, a) bitwise under any compiler.
        key = jnp.asarray(np.random.default_rng(0).normal(size=c), jnp.float32)
        swap = (a @ key > b @ key)[:, None]
        ctrl = self.pairs(jnp.where(swap, b, a), jnp.where(swap, a, b), **kwargs)
        return ctrl.reshape(*batch, self.cfg.controls)

"""DINOv3 ViT as an ``nnx.Module``, eval mode, equal to transformers' ``DINOv3ViTModel``.

Per image ``x[H, W, C]`` (already normalised):

- patch embedding: the 16×16 stride-16 convolution as one matmul on flattened patches
  (rows/columns past the last whole patch are dropped, as the convolution does);
- tokens ``[CLS, registers, patches]``;
- layers ``x += λ₁·attn(LN₁ x)``, ``x += λ₂·mlp(LN₂ x)`` with 2-D RoPE on the patch tokens'
  queries and keys (patch centres at ``2·(i + ½)/h − 1`` ∈ [−1, 1], frequencies
  ``θ^(−4k/d_head)``, y angles then x angles, tiled twice, ``rotate_half``);
- MLP ``down(act(up x))`` or gated ``down(act(gate x)·up x)``; final LayerNorm.

Q, K and V are one fused ``[c, 3c]`` matmul and gate/up one ``[c, 2i]`` matmul (exact: the
checkpoint's matrices side by side); projections whose bias the config disables carry a
zero bias. RoPE tables are NumPy float64 constants per grid shape (one program per shape).

``matmul_dtype`` (``float32`` or ``bfloat16``) is a keyword of every forward call, exactly
as for the likelihood; the module itself never changes.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx

from jaxrisk.backbone.config import DINOv3Config
from jaxrisk.backbone.loading import read_checkpoint
from jaxrisk.backbone.weights import load_state
from jaxrisk.core.modes import MatmulDtype
from jaxrisk.core.nn import DTYPES, dot, gelu, layer_norm

_ACT = {
    "gelu": gelu,  # erf form: ≤ 1e-6 from float64 (torch's float32 GELU: 1.2e-6)
    "gelu_pytorch_tanh": lambda x: jax.nn.gelu(x, approximate=True),
    "gelu_new": lambda x: jax.nn.gelu(x, approximate=True),
    "silu": jax.nn.silu,
    "swish": jax.nn.silu,
    "relu": jax.nn.relu,
}


def rope_tables(h: int, w: int, config: DINOv3Config) -> tuple[np.ndarray, np.ndarray]:
    """cos, sin ``[prefix + h*w, d_head]`` float32; prefix rows are (1, 0): no rotation."""
    d = config.head_dim
    inv_freq = 1.0 / config.rope_theta ** (np.arange(d // 4) * 4.0 / d)  # [d/4]
    ys = 2.0 * (np.arange(h) + 0.5) / h - 1.0
    xs = 2.0 * (np.arange(w) + 0.5) / w - 1.0
    coords = np.stack(np.meshgrid(ys, xs, indexing="ij"), axis=-1).reshape(h * w, 2)
    angles = 2.0 * math.pi * coords[:, :, None] * inv_freq[None, None, :]  # [h*w, 2, d/4]
    angles = np.tile(angles.reshape(h * w, d // 2), 2)  # [h*w, d]
    p = config.prefix_tokens
    cos = np.concatenate([np.ones((p, d)), np.cos(angles)]).astype(np.float32)
    sin = np.concatenate([np.zeros((p, d)), np.sin(angles)]).astype(np.float32)
    return cos, sin


def _rotate_half(x: jax.Array) -> jax.Array:
    half = x.shape[-1] // 2
    return jnp.concatenate([-x[..., half:], x[..., :half]], axis=-1)


def _init():
    return nnx.initializers.truncated_normal(0.02)


class Dense(nnx.Module):
    """``x @ kernel + bias`` with a selectable matmul input dtype."""

    def __init__(self, fan_in: int, fan_out: int, *, rngs: nnx.Rngs):
        self.kernel = nnx.Param(_init()(rngs.params(), (fan_in, fan_out)))
        self.bias = nnx.Param(jnp.zeros((fan_out,), jnp.float32))

    def __call__(self, x: jax.Array, matmul_dtype: MatmulDtype = "float32") -> jax.Array:
        return dot(x, self.kernel[...], matmul_dtype) + self.bias[...]


# Above this many score bytes per call, attention runs one (image, head, query block) at a
# time so the scores stay in cache; below it, all heads at once (fewer, larger ops).
_SCORE_BYTES = 32 * 2**20
_BLOCK_BYTES = 4 * 2**20


def softmax_attention(q: jax.Array, k: jax.Array, v: jax.Array, dtype: MatmulDtype) -> jax.Array:
    """softmax(q kᵀ) v for ``q[..., Q, d]``, ``k, v[..., T, d]`` (q pre-scaled).

    Normalises after the value product (divides ``[Q, d]``, not ``[Q, T]``); softmax in
    float32 whatever the matmul dtype.
    """
    scores = dot(q, k, dtype, "...qd,...kd->...qk")
    # e in the matmul dtype straight from the exp (one bfloat16 pass, no float32 copy to
    # convert); its row sums from the same rounded weights the value product uses
    e = jnp.exp(scores - scores.max(-1, keepdims=True)).astype(DTYPES[dtype])
    total = jnp.sum(e, axis=-1, keepdims=True, dtype=jnp.float32)
    return dot(e, v, dtype, "...qk,...kd->...qd") / total


def attend(q: jax.Array, k: jax.Array, v: jax.Array, dtype: MatmulDtype = "float32") -> jax.Array:
    """Attention of ``q, k, v[b, heads, T, d]`` (q pre-scaled), cache-blocked for long T.

    Exact: query blocks are independent rows of the same softmax.
    """
    b, heads, n, d = q.shape
    if b * heads * n * n * 4 <= _SCORE_BYTES:
        return softmax_attention(q, k, v, dtype)
    block = int(min(n, max(64, _BLOCK_BYTES // (4 * n))))
    count = -(-n // block)
    block = -(-n // count)  # evened out: 1,797 queries are 4 blocks of 450, not of 583
    pad = count * block - n
    qb = jnp.pad(q, ((0, 0), (0, 0), (0, pad), (0, 0))).reshape(b * heads, count, block, d)
    kv = (k.reshape(b * heads, n, d), v.reshape(b * heads, n, d))

    def one_head(args):
        q_, k_, v_ = args
        return jax.lax.map(lambda x: softmax_attention(x, k_, v_, dtype), q_)

    out = jax.lax.map(one_head, (qb, *kv))  # [b*heads, count, block, d]
    return out.reshape(b, heads, count * block, d)[:, :, :n]


class Layer(nnx.Module):
    """One pre-LayerNorm transformer layer with LayerScale."""

    def __init__(self, config: DINOv3Config, *, rngs: nnx.Rngs):
        c, i = config.hidden_size, config.intermediate_size
        eps = config.layer_norm_eps
        self.heads = config.num_attention_heads
        self.gated = config.use_gated_mlp
        self.act = config.hidden_act
        linear = lambda a, b: Dense(a, b, rngs=rngs)  # noqa: E731
        self.norm1 = layer_norm(c, eps, rngs)
        self.qkv = linear(c, 3 * c)
        self.o_proj = linear(c, c)
        self.layer_scale1 = nnx.Param(jnp.full((c,), config.layerscale_value, jnp.float32))
        self.norm2 = layer_norm(c, eps, rngs)
        self.mlp_in = linear(c, 2 * i if self.gated else i)  # [gate | up] when gated
        self.mlp_out = linear(i, c)
        self.layer_scale2 = nnx.Param(jnp.full((c,), config.layerscale_value, jnp.float32))

    def attention(self, x: jax.Array, cos: jax.Array, sin: jax.Array, dt: MatmulDtype) -> jax.Array:
        """Multi-head self-attention of ``x[b, T, c]`` with RoPE tables ``[T, d]``."""
        b, n, c = x.shape
        d = c // self.heads
        qkv = self.qkv(x, dt).reshape(b, n, 3, self.heads, d)
        q, k, v = qkv[:, :, 0], qkv[:, :, 1], qkv[:, :, 2]  # [b, T, heads, d]
        cos, sin = cos[:, None, :], sin[:, None, :]
        q = (q * cos + _rotate_half(q) * sin) * (d**-0.5)
        k = k * cos + _rotate_half(k) * sin
        heads_first = lambda a: a.transpose(0, 2, 1, 3)  # noqa: E731  [b, heads, T, d]
        out = attend(heads_first(q), heads_first(k), heads_first(v), dt)  # [b, heads, T, d]
        out = out.transpose(0, 2, 1, 3).reshape(b, n, c)
        return self.o_proj(out, dt)

    def mlp(self, x: jax.Array, dt: MatmulDtype) -> jax.Array:
        act = _ACT[self.act]
        hidden = self.mlp_in(x, dt)
        if self.gated:
            gate, up = jnp.split(hidden, 2, axis=-1)
            hidden = act(gate) * up
        else:
            hidden = act(hidden)
        return self.mlp_out(hidden, dt)

    def __call__(
        self, x: jax.Array, cos: jax.Array, sin: jax.Array, matmul_dtype: MatmulDtype = "float32"
    ) -> jax.Array:
        x = x + self.attention(self.norm1(x), cos, sin, matmul_dtype) * self.layer_scale1[...]
        return x + self.mlp(self.norm2(x), matmul_dtype) * self.layer_scale2[...]


class DINOv3(nnx.Module):
    """DINOv3 ViT backbone (eval mode).

    Example::

        model = DINOv3.from_pretrained("facebook/dinov3-vitl16-pretrain-lvd1689m")  # or a dir
        tokens = model(pixel_values)            # [b, 3, H, W] → [b, 1 + R + h*w, c]
        grid = model.patch_features(images)     # [b, H, W, 3] → [b, h, w, c]
    """

    def __init__(self, config: DINOv3Config, *, rngs: nnx.Rngs):
        c = config.hidden_size
        ph, pw = config.patch_size
        self.config = config
        self.patch_kernel = nnx.Param(_init()(rngs.params(), (ph * pw * config.num_channels, c)))
        self.patch_bias = nnx.Param(jnp.zeros((c,), jnp.float32))
        self.cls_token = nnx.Param(_init()(rngs.params(), (1, c)))
        self.register_tokens = nnx.Param(_init()(rngs.params(), (config.num_register_tokens, c)))
        self.layers = nnx.List([Layer(config, rngs=rngs) for _ in range(config.num_hidden_layers)])
        self.norm = layer_norm(c, config.layer_norm_eps, rngs)

    @classmethod
    def from_pretrained(cls, name_or_path: str, *, revision: str | None = None) -> "DINOv3":
        """Load a transformers DINOv3 ViT checkpoint: a ``save_pretrained`` directory or a
        hub id (see :mod:`jaxrisk.backbone.loading`).

        Raises:
            FileNotFoundError: no such directory, or no config.json / safetensors in it.
            OSError: a hub id that cannot be fetched (offline, gated, unknown).
            ValueError: an unsupported config or tensors that do not fit it (listed).
        """
        config, state, source = read_checkpoint(name_or_path, revision)
        try:
            return cls.from_state_dict(state, config)
        except ValueError as err:
            raise ValueError(f"{source!r}: {err}") from err

    @classmethod
    def from_state_dict(cls, state, config: DINOv3Config) -> "DINOv3":
        """A model holding transformers-named weights (NumPy arrays, any float dtype).

        Raises:
            ValueError: listing every missing, unexpected and wrongly shaped tensor.
        """
        model = nnx.eval_shape(lambda: cls(config, rngs=nnx.Rngs(0)))  # no random init cost
        load_state(model, state, config)
        return model

    def grid_shape(self, height: int, width: int) -> tuple[int, int]:
        """Patch grid ``(h, w)`` of an ``height × width`` image (partial patches dropped)."""
        ph, pw = self.config.patch_size
        return height // ph, width // pw

    def embed(self, images: jax.Array, matmul_dtype: MatmulDtype = "float32") -> jax.Array:
        """``images[b, H, W, C]`` → tokens ``[b, prefix + h*w, c]`` before the first layer."""
        cfg = self.config
        b, height, width, channels = images.shape
        ph, pw = cfg.patch_size
        h, w = self.grid_shape(height, width)
        x = images[:, : h * ph, : w * pw].reshape(b, h, ph, w, pw, channels)
        x = x.transpose(0, 1, 3, 2, 4, 5).reshape(b, h * w, ph * pw * channels)
        patches = dot(x, self.patch_kernel[...], matmul_dtype) + self.patch_bias[...]
        prefix = jnp.concatenate([self.cls_token[...], self.register_tokens[...]])
        prefix = jnp.broadcast_to(prefix, (b, *prefix.shape))
        return jnp.concatenate([prefix, patches.astype(prefix.dtype)], axis=1)

    def tokens(self, images: jax.Array, *, matmul_dtype: MatmulDtype = "float32") -> jax.Array:
        """``images[b, H, W, C]`` (normalised) → ``last_hidden_state[b, prefix + h*w, c]``."""
        if images.ndim != 4 or images.shape[-1] != self.config.num_channels:
            raise ValueError(
                f"images must be [b, H, W, {self.config.num_channels}], got shape {images.shape}"
            )
        h, w = self.grid_shape(images.shape[1], images.shape[2])
        if h < 1 or w < 1:
            raise ValueError(
                f"images of {images.shape[1]}×{images.shape[2]} pixels are smaller than one "
                f"{self.config.patch_size} patch"
            )
        cos, sin = (jnp.asarray(a) for a in rope_tables(h, w, self.config))
        x = self.embed(images.astype(jnp.float32), matmul_dtype)
        for layer in self.layers:
            x = layer(x, cos, sin, matmul_dtype)
        return self.norm(x)

    def patch_features(
        self, images: jax.Array, *, matmul_dtype: MatmulDtype = "float32"
    ) -> jax.Array:
        """``images[b, H, W, C]`` → patch tokens as a grid ``[b, h, w, c]`` (not normalised)."""
        h, w = self.grid_shape(images.shape[1], images.shape[2])
        out = self.tokens(images, matmul_dtype=matmul_dtype)[:, self.config.prefix_tokens :]
        return out.reshape(images.shape[0], h, w, -1)  # [b, h, w, c]

    def __call__(
        self, pixel_values: jax.Array, *, matmul_dtype: MatmulDtype = "float32"
    ) -> jax.Array:
        """``pixel_values[b, C, H, W]`` as transformers takes them → ``last_hidden_state``.

        ``matmul_dtype="bfloat16"``: bfloat16 matmul inputs, float32 accumulation,
        LayerNorm, softmax and residuals — about 2× faster on this CPU, approximate.
        """
        if pixel_values.ndim != 4:
            raise ValueError(f"pixel_values must be [b, C, H, W], got shape {pixel_values.shape}")
        return self.tokens(jnp.moveaxis(pixel_values, 1, -1), matmul_dtype=matmul_dtype)

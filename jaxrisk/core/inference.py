"""Inference of the likelihood network as pure functions of its weights, prepared once.

:func:`inference_weights` takes a :class:`~jaxrisk.core.likelihood.RiskField` apart once
per program: kernels in the matmul dtype (a bfloat16 program casts its 13 M weights once,
not in every chunk) and the last block's W₂ folded into the c → p projection. :func:`cross`
then scores all m × B (held, scene) pairs; :func:`pairs` one held object per row.

The math is the module's (:mod:`jaxrisk.core.likelihood`), arranged for XLA's CPU backend
(``benchmarks/bench_likelihood.py`` measures it):

- with two tokens, softmax attention is w₀ = σ((s₀ − s₁)/√d) per head with
  s₀ − s₁ = q·(k₀ − k₁), and the output v₁ + w₀ (v₀ − v₁): one score per head, taken as a
  matmul of q ⊙ (k₀ − k₁) with the 0/1 ``[c, heads]`` head-indicator matrix (XLA's CPU
  library fusions ran the same sum as a reduction over each head's lanes ~4× slower than
  the matmul beside it);
- GELU in its erf form (exact, ~3× faster on CPU than ``jax.nn.gelu(approximate=False)``);
- each activation is cast to the matmul dtype inside the elementwise op that makes it;
  LayerNorm, softmax, residuals and accumulation stay float32.
"""

from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from jaxrisk.core.hardware import warn_if_emulated
from jaxrisk.core.modes import MatmulDtype, check_mode
from jaxrisk.core.nn import DTYPES, dot, gelu

_BLOCK = ("wq", "wk", "wv", "wo", "ff1", "ff2")


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class RiskFieldWeights:
    """A :class:`RiskField`'s weights as inference uses them (a pytree; cfg and dtype static).

    Attributes:
        blocks: per block, LayerNorm scales/biases and ``(kernel, bias)`` of each linear
            layer (kernels in ``matmul_dtype``; the last block has no ``ff2``).
        head: the c → p projection and its W₂-folded twin, and the head MLP.
        cfg: the network's :class:`~jaxrisk.core.likelihood.RiskFieldConfig`.
        matmul_dtype: the dtype of every kernel here.
    """

    blocks: tuple[dict, ...]
    head: dict
    cfg: object = field(metadata=dict(static=True))
    matmul_dtype: MatmulDtype = field(default="float32", metadata=dict(static=True))


def inference_weights(model, matmul_dtype: MatmulDtype = "float32") -> RiskFieldWeights:
    """The weights of ``model`` (a ``RiskField``) prepared for :func:`pairs`/:func:`cross`."""
    dt = DTYPES[check_mode("matmul_dtype", matmul_dtype, MatmulDtype)]
    warn_if_emulated(matmul_dtype)

    def linear(layer):
        return layer.kernel[...].astype(dt), layer.bias[...]

    blocks = []
    for i, block in enumerate(model.blocks):
        names = _BLOCK if i < len(model.blocks) - 1 else _BLOCK[:-1]
        blocks.append(
            dict(
                norm=(block.norm.scale[...], block.norm.bias[...]),
                ff_norm=(block.ff_norm.scale[...], block.ff_norm.bias[...]),
                **{name: linear(getattr(block, name)) for name in names},
            )
        )
    ff2, proj = model.blocks[-1].ff2, model.input_proj
    folded = jnp.dot(ff2.kernel[...], proj.kernel[...], precision="highest")
    folded_bias = jnp.dot(ff2.bias[...], proj.kernel[...], precision="highest") + proj.bias[...]
    head = dict(
        proj=proj.kernel[...].astype(dt),
        folded=(folded.astype(dt), folded_bias),
        mlp_in=linear(model.mlp_in),
        mlp_norm=(model.mlp_norm.scale[...], model.mlp_norm.bias[...]),
        mlp_out=linear(model.mlp_out),
    )
    return RiskFieldWeights(tuple(blocks), head, model.cfg, matmul_dtype)


def normalise(
    x: jax.Array, scale_bias: tuple[jax.Array, jax.Array], eps: float, one_pass: bool = False
) -> jax.Array:
    """PyTorch's LayerNorm over the last axis, float32: two-pass variance, or with
    ``one_pass`` E[x²] − E[x]² (one read of x; for bfloat16 programs, whose matmul inputs
    round far more than the cancellation loses)."""
    scale, bias = scale_bias
    mean = jnp.mean(x, axis=-1, keepdims=True)
    if one_pass:
        var = jnp.maximum(jnp.mean(x * x, axis=-1, keepdims=True) - mean * mean, 0.0)
    else:
        var = jnp.mean(jnp.square(x - mean), axis=-1, keepdims=True)
    return (x - mean) * jax.lax.rsqrt(var + eps) * scale + bias


def _linear(x, kernel_bias, w: RiskFieldWeights):
    kernel, bias = kernel_bias
    return dot(x, kernel, w.matmul_dtype) + bias


def block_qkv(w: RiskFieldWeights, i: int, x: jax.Array) -> tuple[jax.Array, ...]:
    """Q, K, V ``[..., c]`` of LN₁(x) in block ``i``."""
    block = w.blocks[i]
    a = normalise(x, block["norm"], w.cfg.ln_eps, w.matmul_dtype != "float32")
    return tuple(_linear(a, block[name], w) for name in ("wq", "wk", "wv"))


def _mix(q, k0, k1, v0, v1, heads: int) -> jax.Array:
    """v₁ + σ(q·(k₀ − k₁)/√d) (v₀ − v₁) per head; rows broadcast (a shared held token)."""
    c = q.shape[-1]
    dh = c // heads
    indicator = jnp.asarray(np.kron(np.eye(heads), np.ones((dh, 1))), jnp.float32)
    score = jnp.dot(q * (k0 - k1), indicator, precision="highest") * dh**-0.5  # [B, heads]
    w0 = jax.nn.sigmoid(score)[..., None]
    rows = jnp.broadcast_shapes(q.shape[:-1], v0.shape[:-1], v1.shape[:-1])
    dv = jnp.broadcast_to(v0 - v1, (*rows, c)).reshape(*rows, heads, dh)
    return (v1.reshape(*v1.shape[:-1], heads, dh) + w0 * dv).reshape(*rows, c)


@jax.jit
def pairs(
    w: RiskFieldWeights,
    held: jax.Array,
    scene: jax.Array,
    *,
    qkv_held: tuple[jax.Array, ...] | None = None,
    qkv_scene: tuple[jax.Array, ...] | None = None,
) -> jax.Array:
    """Control values ``[B, n]`` for ``held[B0, c]`` (B0 ∈ {1, B}) × ``scene[B, c]``.

    ``qkv_held``/``qkv_scene`` pass the first block's :func:`block_qkv`, precomputed.
    Jitted (a called-alone network compiles once per shape instead of dispatching ~100 ops;
    inside a caller's ``jit``/``vmap``/``grad`` it is simply inlined).
    """
    cfg, fast = w.cfg, w.matmul_dtype != "float32"
    x0, x1 = held.astype(jnp.float32), scene.astype(jnp.float32)
    qkv0 = block_qkv(w, 0, x0) if qkv_held is None else qkv_held
    qkv1 = block_qkv(w, 0, x1) if qkv_scene is None else qkv_scene
    last = len(w.blocks) - 1
    for i, block in enumerate(w.blocks):
        if i:
            qkv0, qkv1 = block_qkv(w, i, x0), block_qkv(w, i, x1)
        (q0, k0, v0), (q1, k1, v1) = qkv0, qkv1
        ys = [
            x + _linear(_mix(q, k0, k1, v0, v1, cfg.heads), block["wo"], w)
            for x, q in ((x0, q0), (x1, q1))
        ]
        hidden = [
            gelu(_linear(normalise(y, block["ff_norm"], cfg.ln_eps, fast), block["ff1"], w))
            for y in ys
        ]
        skips = [y + x if cfg.double_residual else y for y, x in zip(ys, (x0, x1), strict=True)]
        if i < last:
            x0, x1 = (s + _linear(f, block["ff2"], w) for s, f in zip(skips, hidden, strict=True))
    head = w.head
    # The last FFN output only feeds the c → p projection: W₂ and W_p are one c → p matrix.
    p0, p1 = (
        dot(s, head["proj"], w.matmul_dtype) + _linear(f, head["folded"], w)
        for s, f in zip(skips, hidden, strict=True)
    )

    def mlp(a, b):
        z = _linear(jnp.concatenate([a, b], axis=-1), head["mlp_in"], w)
        return _linear(jax.nn.relu(normalise(z, head["mlp_norm"], cfg.ln_eps)), head["mlp_out"], w)

    return monotone(0.5 * (mlp(p0, p1) + mlp(p1, p0)))


@jax.jit
def cross(w: RiskFieldWeights, held: jax.Array, scene: jax.Array) -> jax.Array:
    """All m × B pairs of ``held[m, c]`` and ``scene[B, c]`` → ``[m, B, n]``.

    The first block's LayerNorm and Q/K/V run once per held object and once per scene
    cell, not once per pair (exact).
    """
    held, scene = held.astype(jnp.float32), scene.astype(jnp.float32)
    qkv_scene = block_qkv(w, 0, scene)

    def one(x0, qkv0):
        return pairs(w, x0[None], scene, qkv_held=tuple(a[None] for a in qkv0), qkv_scene=qkv_scene)

    return jax.vmap(one)(held, block_qkv(w, 0, held))


def monotone(z: jax.Array) -> jax.Array:
    """ctrl = cumsum(softplus(z)) / (1 + Σ softplus(z)): strictly increasing in (0, 1)."""
    cum = jnp.cumsum(jax.nn.softplus(z), axis=-1)
    return cum / (1.0 + cum[..., -1:])

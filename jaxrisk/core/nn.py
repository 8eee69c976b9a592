"""What the two networks share: the matmul precision setting, LayerNorm, GELU, split modules.

Both the likelihood (:class:`jaxrisk.core.likelihood.RiskField`) and the DINOv3 backbone
take ``matmul_dtype`` the same way — a :data:`~jaxrisk.core.modes.MatmulDtype` keyword of
the forward call, never a module attribute — and multiply through :func:`dot`.
"""

from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx

from jaxrisk.core.hardware import warn_if_emulated
from jaxrisk.core.modes import MatmulDtype, check_mode

DTYPES = {"float32": jnp.float32, "bfloat16": jnp.bfloat16}
"""The jnp dtype of each :data:`~jaxrisk.core.modes.MatmulDtype`."""


def dot(x: jax.Array, y: jax.Array, matmul_dtype: MatmulDtype = "float32", spec: str | None = None):
    """``x @ y`` (or ``einsum(spec, x, y)``) with inputs in ``matmul_dtype``, float32 out.

    ``bfloat16`` inputs keep float32 accumulation (``preferred_element_type``): on CPUs
    with AVX-512-BF16/AMX about 2× faster than float32, approximate; emulated and slower
    elsewhere (:mod:`jaxrisk.core.hardware`).
    """
    dt = DTYPES[check_mode("matmul_dtype", matmul_dtype, MatmulDtype)]
    x, y = x.astype(dt), y.astype(dt)
    if spec is None:
        return jnp.dot(x, y, preferred_element_type=jnp.float32)
    return jnp.einsum(spec, x, y, preferred_element_type=jnp.float32)


def gelu(x: jax.Array) -> jax.Array:
    """Exact (erf) GELU, as PyTorch's ``nn.GELU()``: within 1e-6 of float64, and ~3x faster
    on CPU than ``jax.nn.gelu(approximate=False)`` (which goes through erfc)."""
    return 0.5 * x * (1.0 + jax.lax.erf(x * (2.0**-0.5)))


def dense(x: jax.Array, layer, matmul_dtype: MatmulDtype = "float32") -> jax.Array:
    """``x @ layer.kernel + layer.bias`` for an ``nnx.Linear``-like layer."""
    return dot(x, layer.kernel[...], matmul_dtype) + layer.bias[...]


def layer_norm(features: int, eps: float, rngs: nnx.Rngs) -> nnx.LayerNorm:
    """PyTorch's LayerNorm: exact (two-pass) variance, ε as given."""
    return nnx.LayerNorm(features, epsilon=eps, use_fast_variance=False, rngs=rngs)


def parameter_count(module: nnx.Module) -> int:
    """Number of scalar parameters in ``module``."""
    leaves = jax.tree_util.tree_leaves(nnx.state(module, nnx.Param))
    return int(sum(np.prod(x.shape) for x in leaves))


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Network:
    """An ``nnx`` module split once: its parameters (pytree leaves) and its graph (static).

    Pass it into ``jax.jit``/``vmap``/``grad`` like any pytree and :meth:`module` it inside
    the traced function: no graph traversal per call.
    """

    params: nnx.State
    graphdef: nnx.GraphDef = field(metadata=dict(static=True))

    @classmethod
    def of(cls, module: nnx.Module) -> "Network":
        graphdef, params = nnx.split(module, nnx.Param)
        return cls(params, graphdef)

    def module(self) -> nnx.Module:
        """The module holding these parameters (tracers inside a transformation)."""
        return nnx.merge(self.graphdef, self.params)


def cast_kernels(network: Network, matmul_dtype: MatmulDtype) -> Network:
    """``network`` with every matmul kernel (a parameter named ``*kernel``) stored in
    ``matmul_dtype``; biases, norms and tokens stay float32.

    Cast once, outside the program: a bfloat16 program then never converts its weights per
    call (for ViT-S at 224², batch 8, the per-call casts were a quarter of the time).
    """
    dt = DTYPES[check_mode("matmul_dtype", matmul_dtype, MatmulDtype)]
    warn_if_emulated(matmul_dtype)

    def cast(path, x):
        names = [str(getattr(k, "key", getattr(k, "name", ""))) for k in path]
        return x.astype(dt) if any(n.endswith("kernel") for n in names) else x

    return Network(jax.tree_util.tree_map_with_path(cast, network.params), network.graphdef)

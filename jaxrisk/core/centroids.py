"""The centroid likelihood: the network once per (held object, LUT centroid) pair.

For world-model planners whose rollouts are predicted feature frames, the scene changes
per rollout and no map can be built once; the network pass per cell then dominates. The
object LUT already tells which centroids a cell is near, so (opt-in,
``ScoreConfig(likelihood="centroids")``) the likelihood is taken from the curves of those
centroids instead, evaluated once per program:

    ctrl(held, φ) ≈ Σ_{j ∈ top-k(φ)} w_j · ctrl(held, μ_j),  w = softmax(temperature · cos(φ, μ_j))

with k = ``likelihood_top_k`` (1: the nearest centroid's curve) and the prior's
temperature. A frame then costs the cosine matmul the prior needs anyway. A convex
combination of increasing control vectors is increasing, so every curve stays a CDF. The
network stays the default; ``benchmarks/bench_plan.py`` measures the error.
"""

import jax
import jax.numpy as jnp

from jaxrisk.core.bundle import ModelBundle
from jaxrisk.core.config import ScoreConfig
from jaxrisk.core.inference import RiskFieldWeights
from jaxrisk.core.inputs import HeldObjects


def centroid_curves(
    bundle: ModelBundle,
    held: HeldObjects,
    config: ScoreConfig = ScoreConfig(),
    weights: RiskFieldWeights | None = None,
) -> jax.Array:
    """The network's control values for every held object × LUT centroid: ``[m, Q, n]``."""
    return bundle.model.cross(
        held.features,
        bundle.object_lut.centroids,
        matmul_dtype=config.matmul_dtype,
        weights=weights,
    )


def network_constants(
    bundle: ModelBundle, held: HeldObjects, config: ScoreConfig, weights
) -> jax.Array | None:
    """The centroid curves when ``config`` asks for them (once per program), else None."""
    if config.likelihood != "centroids":
        return None
    return centroid_curves(bundle, held, config, weights)


def mixture_likelihood(
    curves: jax.Array, cos: jax.Array, top_k: int, temperature: float
) -> jax.Array:
    """Control values ``[m, N, n]`` of cells with cosines ``cos[N, Q]`` to the centroids.

    Args:
        curves: :func:`centroid_curves` ``[m, Q, n]``.
        cos: ``[N, Q]`` cosine of each cell to each centroid.
        top_k: centroids mixed per cell (1: the nearest one's curve).
        temperature: softmax temperature of the mixture weights.
    """
    k = min(top_k, cos.shape[-1])
    if k == 1:
        return curves[:, jnp.argmax(cos, axis=-1)]
    top_cos, top_idx = jax.lax.top_k(cos, k)  # [N, k]
    weights = jax.nn.softmax(temperature * top_cos, axis=-1)
    return jnp.einsum("nk,mnkc->mnc", weights, curves[:, top_idx])

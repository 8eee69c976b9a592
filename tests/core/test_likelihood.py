"""RiskField against a PyTorch module written from the original architecture, and its invariants."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import torch
from flax import nnx

from jaxrisk.core.likelihood import RiskField, RiskFieldConfig
from jaxrisk.core.nn import parameter_count
from tests.torch_helpers import torch_twin

tiny, small, paper = RiskFieldConfig.tiny, RiskFieldConfig.small, RiskFieldConfig.paper

CONFIGS = {
    "tiny": tiny(),
    "single_residual_3_layers": dataclasses.replace(tiny(), layers=3, double_residual=False),
    "one_layer_odd_sizes": RiskFieldConfig(
        features=24, heads=3, layers=1, projection=8, hidden=20, controls=7
    ),
}


def inputs(rng, c, batch=9):
    unit = lambda x: x / np.linalg.norm(x, axis=-1, keepdims=True)  # noqa: E731
    return (
        unit(rng.normal(size=(batch, c))).astype(np.float32),
        unit(rng.normal(size=(batch, c))).astype(np.float32),
    )


@pytest.mark.parametrize("name", list(CONFIGS))
def test_matches_pytorch_module(rng, name):
    model = RiskField(CONFIGS[name], rngs=nnx.Rngs(1))
    a, b = inputs(rng, model.cfg.features)
    got = np.asarray(model(a, b))
    with torch.no_grad():
        ref32 = torch_twin(model)(torch.tensor(a), torch.tensor(b)).numpy()
        ref64 = torch_twin(model, torch.float64)(
            torch.tensor(a, dtype=torch.float64), torch.tensor(b, dtype=torch.float64)
        ).numpy()
    # ≤ 1e-5 relative to the float64 evaluation of the same weights; and to torch float32
    np.testing.assert_allclose(got, ref64, rtol=1e-5, atol=0)
    np.testing.assert_allclose(got, ref32, rtol=1e-5, atol=0)


def test_swapping_inputs_is_bitwise_symmetric(rng):
    model = RiskField(tiny(), rngs=nnx.Rngs(2))
    a, b = inputs(rng, 32, batch=64)
    f = jax.jit(lambda x, y: model(x, y))
    assert np.array_equal(np.asarray(f(a, b)), np.asarray(f(b, a)))


def test_output_strictly_increasing_inside_unit_interval(rng):
    model = RiskField(tiny(), rngs=nnx.Rngs(3))
    a, b = inputs(rng, 32, batch=256)
    ctrl = np.asarray(model(10 * a, -5 * b))  # also far from unit inputs
    assert ctrl.shape == (256, 10)
    assert np.all(ctrl > 0) and np.all(ctrl < 1)
    assert np.all(np.diff(ctrl, axis=-1) > 0)


def test_shared_held_token_equals_broadcast(rng):
    model = RiskField(tiny(), rngs=nnx.Rngs(4))
    a, b = inputs(rng, 32, batch=16)
    shared = np.asarray(model.pairs(a[:1], b))
    broadcast = np.asarray(model(np.broadcast_to(a[:1], b.shape), b))
    np.testing.assert_allclose(shared, broadcast, rtol=1e-6, atol=0)
    # arbitrary batch shapes broadcast like NumPy
    grid = model(a[:2, None, :], b[None, :5, :])
    assert grid.shape == (2, 5, 10)
    np.testing.assert_allclose(np.asarray(grid[1, 3]), np.asarray(model(a[1], b[3])), rtol=1e-6)


def test_training_path_without_dropout_equals_inference(rng):
    """The training composition (no W₂·W_p fold) equals inference when dropout is off."""
    model = RiskField(dataclasses.replace(tiny(), dropout=0.0), rngs=nnx.Rngs(5))
    a, b = inputs(rng, 32)
    train = np.asarray(model.pairs(a, b, rngs=nnx.Rngs(dropout=0)))
    np.testing.assert_allclose(train, np.asarray(model.pairs(a, b)), rtol=1e-6, atol=1e-7)
    noisy = RiskField(tiny(), rngs=nnx.Rngs(5))  # dropout 0.1 changes the output in training
    assert not np.allclose(noisy.pairs(a, b, rngs=nnx.Rngs(dropout=0)), noisy.pairs(a, b))


def test_bfloat16_matmuls_are_close(rng):
    model = RiskField(tiny(), rngs=nnx.Rngs(6))
    a, b = inputs(rng, 32, batch=64)
    f32 = np.asarray(model.pairs(a, b))
    bf16 = np.asarray(model.pairs(a, b, matmul_dtype="bfloat16"))
    # measured on tiny() over 6 seeds: max 0.85-1.3e-3, mean 1.6-2.1e-4
    assert np.abs(bf16 - f32).max() < 5e-3 and np.abs(bf16 - f32).mean() < 1e-3
    assert not np.array_equal(bf16, f32)


@pytest.mark.parametrize("one_pass", [False, True])
def test_layer_norm_of_inference_matches_float64(rng, one_pass):
    from jaxrisk.core.inference import normalise

    x = (3.0 + rng.normal(size=(64, 48))).astype(np.float32)  # an offset: the hard case
    scale, bias = rng.normal(size=48).astype(np.float32), rng.normal(size=48).astype(np.float32)
    x64 = x.astype(np.float64)
    want = (x64 - x64.mean(-1, keepdims=True)) / np.sqrt(x64.var(-1, keepdims=True) + 1e-5)
    got = np.asarray(normalise(jnp.asarray(x), (scale, bias), 1e-5, one_pass))
    np.testing.assert_allclose(got, want * scale + bias, rtol=0, atol=2e-5 if one_pass else 3e-6)


def test_parameter_counts():
    assert parameter_count(RiskField(paper(), rngs=nnx.Rngs(0))) == 13_134_602
    assert parameter_count(RiskField(small(), rngs=nnx.Rngs(0))) < 2_000_000


@pytest.mark.parametrize(
    "bad",
    [
        dict(features=30, heads=4),
        dict(controls=1),
        dict(max_distance=0.0),
        dict(dropout=1.0),
        dict(layers=0),
    ],
)
def test_config_validation(bad):
    with pytest.raises(ValueError, match="RiskFieldConfig"):
        dataclasses.replace(tiny(), **bad)


def test_cross_equals_pairs_per_held_object(rng):
    model = RiskField(tiny(), rngs=nnx.Rngs(7))
    a, b = inputs(rng, 32, batch=11)
    cross = np.asarray(model.cross(a[:3], b))
    assert cross.shape == (3, 11, 10)
    for k in range(3):
        np.testing.assert_allclose(cross[k], np.asarray(model.pairs(a[k : k + 1], b)), rtol=1e-6)


def test_prepared_weights_are_reused_and_checked(rng):
    model = RiskField(tiny(), rngs=nnx.Rngs(8))
    a, b = inputs(rng, 32, batch=5)
    weights = model.inference_weights("bfloat16")
    assert weights.blocks[0]["wq"][0].dtype == jnp.bfloat16  # kernel cast, bias float32
    assert weights.blocks[0]["wq"][1].dtype == jnp.float32
    got = model.cross(a[:2], b, matmul_dtype="bfloat16", weights=weights)
    np.testing.assert_array_equal(got, model.cross(a[:2], b, matmul_dtype="bfloat16"))
    with pytest.raises(ValueError, match="prepared for matmul_dtype='bfloat16'"):
        model.cross(a[:2], b, weights=weights)
    other = RiskField(dataclasses.replace(tiny(), layers=3), rngs=nnx.Rngs(8))
    with pytest.raises(ValueError, match="prepared from a network with"):
        other.cross(a[:2], b, matmul_dtype="bfloat16", weights=weights)
    # a pytree: through jit as an argument, cfg and dtype static
    f = jax.jit(lambda w, x, y: model.cross(x, y, matmul_dtype="bfloat16", weights=w))
    np.testing.assert_allclose(f(weights, a[:2], b), got, rtol=1e-6, atol=1e-7)


def test_inference_composes_with_grad_and_vmap(rng):
    """jax.grad through the inference path equals the gradient of the plain composition of
    the blocks (the training path without dropout: the original attention formula)."""
    model = RiskField(dataclasses.replace(tiny(), dropout=0.0), rngs=nnx.Rngs(9))
    a, b = inputs(rng, 32, batch=6)
    weights = model.inference_weights()

    def inferred(scene):
        return model.cross(a[:2], scene, weights=weights).sum()

    def composed(scene):  # every (held, scene) pair as its own row
        rows = (jnp.repeat(a[:2], len(b), axis=0), jnp.tile(scene, (2, 1)))
        return model.pairs(*rows, rngs=nnx.Rngs(dropout=0)).sum()

    grad = np.asarray(jax.jit(jax.grad(inferred))(jnp.asarray(b)))
    assert np.isfinite(grad).all() and np.abs(grad).max() > 1e-3
    want = np.asarray(jax.jit(jax.grad(composed))(jnp.asarray(b)))
    np.testing.assert_allclose(grad, want, atol=2e-6)
    per_held = jax.jit(jax.vmap(lambda h: model.cross(h[None], b, weights=weights)[0]))(a[:3])
    together = jax.jit(lambda h: model.cross(h, b, weights=weights))(a[:3])
    np.testing.assert_allclose(per_held, together, atol=1e-6)

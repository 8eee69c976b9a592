"""The centroid likelihood (``ScoreConfig(likelihood="centroids")``) against float64
references: the PyTorch twin of the network evaluated at every LUT centroid, then the
nearest centroid's curve or the softmax mixture over the top-k in NumPy float64; and the
invariant that at the centroids themselves it *is* the network."""

import numpy as np
import pytest
import torch

from jaxrisk import PointSet, ScoreConfig, Scorer, build_risk_map
from jaxrisk.core.prior import PriorConfig
from jaxrisk.core.stages import cell_fields
from tests.helpers import unit
from tests.scorer_reference import reference_cells
from tests.torch_helpers import torch_twin

PRIOR = PriorConfig(mode="expected", tau=0.5, temperature=12.0)


def reference_curves(bundle, held) -> np.ndarray:
    """Float64 network control values ``[m, Q, n]`` at every centroid."""
    net = torch_twin(bundle.model, torch.float64)
    cents = np.asarray(bundle.object_lut.centroids, np.float64)
    out = []
    for feat in np.asarray(held.features, np.float64):
        with torch.no_grad():
            pair = torch.tensor(np.broadcast_to(feat, cents.shape).copy())
            out.append(net(pair, torch.tensor(cents)).numpy())
    return np.stack(out)


def np_mixture(curves, cells, cents, k, temperature) -> np.ndarray:
    cos = cells @ cents.T  # [N, Q]
    top = np.argsort(-cos, axis=1)[:, :k]
    z = temperature * np.take_along_axis(cos, top, 1)
    w = np.exp(z - z.max(1, keepdims=True))
    w /= w.sum(1, keepdims=True)
    return np.einsum("nk,mnkc->nmc", w, curves[:, top])  # [N, m, n]


@pytest.fixture(scope="module")
def held(bundle):
    from jaxrisk import held_objects

    return held_objects(bundle, ["solo cup", "knife"])


@pytest.fixture(scope="module")
def cells(bundle):
    rng = np.random.default_rng(5)
    cents = np.asarray(bundle.object_lut.centroids, np.float64)
    return unit(cents[rng.integers(0, len(cents), 40)] + 0.3 * rng.normal(size=(40, 32)))


@pytest.mark.parametrize("top_k, temperature", [(1, 20.0), (3, 20.0), (3, 5.0)])
def test_cell_fields_take_the_centroid_curves(bundle, held, cells, top_k, temperature):
    config = ScoreConfig(
        prior=PRIOR,
        likelihood="centroids",
        likelihood_top_k=top_k,
        likelihood_temperature=temperature,
    )
    got = cell_fields(bundle, held, cells.astype(np.float32), config)
    curves = reference_curves(bundle, held)
    cents = np.asarray(bundle.object_lut.centroids, np.float64)
    want = np_mixture(curves, cells, cents, top_k, temperature)  # its own temperature
    np.testing.assert_allclose(np.asarray(got.ctrl), want, rtol=0, atol=3e-6)
    # still CDF control values: strictly increasing in (0, 1)
    ctrl = np.asarray(got.ctrl)
    assert np.all(np.diff(ctrl, axis=-1) > 0) and ctrl.min() > 0 and ctrl.max() < 1
    # the prior is untouched by the likelihood mode
    _, h, why, cat = reference_cells(bundle, held, cells, config)
    np.testing.assert_allclose(np.asarray(got.prior), h, rtol=0, atol=2e-6)
    np.testing.assert_array_equal(np.asarray(got.reason), why)
    np.testing.assert_array_equal(np.asarray(got.category), cat)


@pytest.mark.slow  # the network on every centroid
def test_at_the_centroids_it_is_the_network(bundle, held):
    """Scenes made of exact centroids: the nearest-centroid likelihood scores like the network."""
    rng = np.random.default_rng(2)
    cents = np.asarray(bundle.object_lut.centroids)
    feats = cents[rng.integers(0, len(cents), size=(2, 3, 4, 5))]  # [b, t, h, w, c]
    depth = rng.uniform(0.5, 1.5, size=(2, 3, 32, 40)).astype(np.float32)
    k = np.array([40.0, 40.0, 20.0, 16.0], np.float32)
    pos = rng.uniform(-0.2, 0.2, size=(2, 3, 2, 3)).astype(np.float32) + [0, 0, 0.6]
    results = {}
    for mode in ("network", "centroids"):
        scorer = Scorer(bundle, ScoreConfig(likelihood=mode, frames_per_chunk=3))
        results[mode] = scorer(feats, depth, held, intrinsics=k, held_position=pos)
    np.testing.assert_allclose(
        np.asarray(results["centroids"].frame_values),
        np.asarray(results["network"].frame_values),
        rtol=0,
        atol=1e-5,
    )
    # and the risk map takes the same path
    maps = {
        mode: build_risk_map(
            bundle,
            feats[0, 0],
            depth[0, 0],
            held,
            intrinsics=k,
            points=PointSet("cells"),
            config=ScoreConfig(likelihood=mode),
        )
        for mode in ("network", "centroids")
    }
    np.testing.assert_allclose(
        np.asarray(maps["centroids"].ctrl), np.asarray(maps["network"].ctrl), rtol=0, atol=1e-5
    )


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (
            dict(likelihood="fast"),
            r"ScoreConfig.likelihood must be one of \('network', 'centroids'\)",
        ),
        (dict(likelihood_top_k=0), r"ScoreConfig.likelihood_top_k must be an int ≥ 1, got 0"),
        (
            dict(likelihood_temperature=0.0),
            r"ScoreConfig.likelihood_temperature must be a finite number > 0, got 0.0",
        ),
    ],
)
def test_bad_likelihood_settings_are_named(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ScoreConfig(**kwargs)

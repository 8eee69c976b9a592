"""The scorer end to end: float64 reference, transforms (batching, chunking, values-only,
no retrace) and invalid depth."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jaxrisk import HeldObjects, ScoreConfig, Scorer, held_objects, score
from jaxrisk.core.prior import PriorConfig
from tests.scorer_reference import reference_scores

B, T, h, w, H, W, C = 2, 3, 3, 4, 10, 13, 32  # non-integer grid → pixel ratios
K = np.array([14.0, 12.0, 5.5, 4.0], np.float32)


@pytest.fixture(scope="module")
def batch(bundle):
    rng = np.random.default_rng(7)
    cents = np.asarray(bundle.object_lut.centroids)
    # cells near centroids (known categories) plus a few far from all (unknown)
    feats = cents[rng.integers(0, len(cents), size=(B, T, h, w))] + 0.3 * rng.normal(
        size=(B, T, h, w, C)
    )
    feats[0, 0, 0, 0] = rng.normal(size=C) * 5
    depth = rng.uniform(0.2, 1.5, size=(B, T, H, W)).astype(np.float32)
    depth[0, 1, :2] = np.nan
    depth[1, 0, 3:5, 2:9] = 0.0
    depth[1, 2] = -1.0  # a frame with no valid pixel
    pos = rng.uniform(-0.3, 0.3, size=(B, T, 2, 3)).astype(np.float32)
    pos[..., 2] += 0.7
    return dict(features=feats.astype(np.float32), depth=depth, pos=pos)


def run(scorer, batch, held, **kw):
    if not isinstance(held, HeldObjects):
        held = held_objects(scorer.bundle, names=held)
    return scorer(
        batch["features"], batch["depth"], held, intrinsics=K, held_position=batch["pos"], **kw
    )


@pytest.fixture(scope="module")
def images_scorer(bundle):
    return Scorer(bundle, ScoreConfig(outputs="images", prior=PriorConfig(tau=0.5)))


@pytest.fixture(scope="module")
def values_scorer(bundle):
    return Scorer(
        bundle, ScoreConfig(prior=PriorConfig(tau=0.5), frames_per_chunk=4, pairs_per_chunk=5)
    )


def test_grid_path_matches_float64_reference(bundle, batch, images_scorer):
    held = held_objects(images_scorer.bundle, names=["solo cup", "knife"])
    res = run(images_scorer, batch, held)
    ref = reference_scores(
        bundle,
        images_scorer.config,
        batch["features"],
        batch["depth"],
        np.asarray(held.features, np.float64),
        np.asarray(held.category),
        K,
        batch["pos"],
    )
    np.testing.assert_allclose(np.asarray(res.frame_values), ref["values"], rtol=0, atol=2e-5)
    np.testing.assert_array_equal(np.asarray(res.frame_valid), ref["valid"])
    np.testing.assert_allclose(np.asarray(res.trajectory_values), ref["traj"], rtol=0, atol=2e-5)
    np.testing.assert_allclose(np.asarray(res.images.risk), ref["risk"], rtol=0, atol=2e-5)
    # ids from the cell under each pixel centre (torch's nearest-exact), 10×13 from 3×4
    np.testing.assert_array_equal(np.asarray(res.images.category), ref["category"])
    np.testing.assert_array_equal(np.asarray(res.images.reason), ref["reason"])
    assert not ref["valid"][1, 2].any() and np.all(np.asarray(res.frame_values)[1, 2] == 1.0)
    order = np.argsort(ref["traj"], axis=0, kind="stable")
    assert np.array_equal(np.asarray(res.ranking), order)
    assert (np.asarray(res.images.category) == -1).any()  # the far-off cell is unknown


@pytest.mark.parametrize(
    "mode, resolution",
    [("vote", "pixel"), ("expected", "grid"), ("expected", "pixel")],
)
def test_prior_modes_resolutions_and_depth_gauss_match_reference(bundle, batch, mode, resolution):
    cfg = ScoreConfig(
        distance="depth",
        modulation="gauss",
        resolution=resolution,
        prior=PriorConfig(mode=mode, tau=0.5),
        outputs="images",
        pairs_per_chunk=50,
    )
    scorer = Scorer(bundle, cfg)
    held = held_objects(scorer.bundle, names=["laptop"])
    res = scorer(batch["features"], batch["depth"], held)
    ref = reference_scores(
        bundle,
        cfg,
        batch["features"],
        batch["depth"],
        np.asarray(held.features, np.float64),
        np.asarray(held.category),
    )
    np.testing.assert_allclose(np.asarray(res.frame_values), ref["values"], rtol=0, atol=2e-5)
    np.testing.assert_allclose(np.asarray(res.trajectory_values), ref["traj"], rtol=0, atol=2e-5)
    np.testing.assert_allclose(np.asarray(res.images.risk), ref["risk"], rtol=0, atol=2e-5)
    np.testing.assert_array_equal(np.asarray(res.images.category), ref["category"])


def test_values_only_chunked_equals_full_unchunked(batch, images_scorer, values_scorer):
    held = held_objects(images_scorer.bundle, names=["solo cup", "knife"])
    full = run(images_scorer, batch, held)
    fast = run(values_scorer, batch, held)  # chunks of 4 frames and 5 pairs: overlapping tails
    assert fast.images is None
    np.testing.assert_allclose(
        np.asarray(fast.frame_values), np.asarray(full.frame_values), atol=1e-6
    )
    np.testing.assert_array_equal(np.asarray(fast.ranking), np.asarray(full.ranking))


def test_batched_equals_per_item_loop(batch, images_scorer):
    held = held_objects(images_scorer.bundle, names=["solo cup", "knife"])
    full = run(images_scorer, batch, held)
    for i in range(B):
        for k, name in enumerate(["solo cup", "knife"]):
            one = images_scorer(
                batch["features"][i : i + 1],
                batch["depth"][i : i + 1],
                held_objects(images_scorer.bundle, names=[name]),
                intrinsics=K,
                held_position=batch["pos"][i : i + 1, :, k : k + 1],
            )
            np.testing.assert_allclose(
                np.asarray(one.frame_values)[0, :, 0],
                np.asarray(full.frame_values)[i, :, k],
                atol=1e-6,
            )
            np.testing.assert_allclose(
                np.asarray(one.images.risk)[0, :, 0],
                np.asarray(full.images.risk)[i, :, k],
                atol=1e-6,
            )


def test_second_call_with_equal_shapes_does_not_retrace(bundle, batch, monkeypatch):
    import jaxrisk.core.scorer

    traces = []

    def counted(*args, **kwargs):  # runs once per trace of the jitted program
        traces.append(1)
        return score(*args, **kwargs)

    program = jax.jit(counted, static_argnames=("config",))
    monkeypatch.setattr(jaxrisk.core.scorer, "_SCORE", program)
    scorer = Scorer(bundle, ScoreConfig())
    run(scorer, batch, ["solo cup", "knife"])
    assert len(traces) == 1
    other = dict(batch, features=batch["features"] * 2, depth=batch["depth"] + 0.1)
    run(scorer, other, ["table", "laptop"])  # new values, new held objects, same shapes
    assert len(traces) == 1
    run(scorer, dict(batch, pos=batch["pos"][:, :, :1].repeat(3, 2)), ["table", "knife", "laptop"])
    assert len(traces) == 2  # m changed: one new program
    run(Scorer(bundle, ScoreConfig()), batch, ["knife", "table"])  # another Scorer, equal config
    assert len(traces) == 2  # shares the compiled program


def test_held_by_feature_and_unknown_objects(bundle, batch, images_scorer):
    lut = bundle.object_lut
    by_name = held_objects(images_scorer.bundle, names=["knife"])
    by_feat = held_objects(
        images_scorer.bundle,
        features=np.asarray(by_name.features),
        prior=images_scorer.config.prior,
    )
    assert by_feat.category.tolist() == [lut.index("knife")]
    far = np.zeros((1, C), np.float32)
    far[0, 0] = 1.0
    unknown = held_objects(bundle, features=far, prior=PriorConfig(tau=0.99))
    assert unknown.category.tolist() == [-1] and unknown.names == ("unknown",)
    with pytest.raises(TypeError, match="held.category must be integer"):
        run(images_scorer, batch, HeldObjects(by_name.features, by_name.category * 1.0))


_hyp_scorer = {}


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    pattern=st.lists(
        st.sampled_from(["ok", "nan", "zero", "neg", "inf"]), min_size=B * T * 4, max_size=B * T * 4
    ),
    all_bad=st.booleans(),
    bad_position=st.booleans(),
)
def test_no_nan_whatever_the_invalid_depth(bundle, batch, pattern, all_bad, bad_position):
    if "s" not in _hyp_scorer:
        _hyp_scorer["s"] = Scorer(bundle, ScoreConfig(outputs="images"))
    scorer = _hyp_scorer["s"]
    depth = batch["depth"].copy()
    fill = {"ok": 1.0, "nan": np.nan, "zero": 0.0, "neg": -2.0, "inf": np.inf}
    blocks = np.array([fill[p] for p in pattern], np.float32).reshape(B, T, 2, 2)
    with np.errstate(invalid="ignore"):
        depth = np.kron(blocks, np.ones((5, 7), np.float32))[:, :, :H, :W] * depth
    if all_bad:
        depth[0] = np.nan
    pos = batch["pos"].copy()
    if bad_position:
        pos[1, 0, 0] = np.nan
    res = scorer(
        batch["features"],
        depth,
        held_objects(scorer.bundle, ["solo cup", "knife"]),
        intrinsics=K,
        held_position=pos,
    )
    for x in (res.frame_values, res.trajectory_values, res.images.risk, res.images.viability):
        assert np.all(np.isfinite(np.asarray(x)))
    fv, ok = np.asarray(res.frame_values), np.asarray(res.frame_valid)
    assert np.all(fv[~ok] == 1.0)  # frames with no valid pixel: risk 1, flagged
    assert np.all((fv >= 0) & (fv <= 1))
    if all_bad:
        assert not ok[0].any() and np.all(np.asarray(res.trajectory_values)[0] == 1.0)
        assert not np.asarray(res.trajectory_valid)[0].any()
    if bad_position:
        assert not ok[1, 0, 0]


def test_bfloat16_inputs_are_accepted(bundle, batch):
    scorer = Scorer(bundle, ScoreConfig())
    f32 = run(scorer, batch, ["solo cup", "knife"])
    half = dict(batch, features=batch["features"].astype(jnp.bfloat16))
    bf16 = run(scorer, half, ["solo cup", "knife"])
    assert np.abs(np.asarray(f32.frame_values) - np.asarray(bf16.frame_values)).max() < 2e-2


def test_bfloat16_mode_is_close(bundle, batch):
    f32 = run(Scorer(bundle, ScoreConfig()), batch, ["solo cup", "knife"])
    bf16 = run(Scorer(bundle, ScoreConfig(matmul_dtype="bfloat16")), batch, ["solo cup", "knife"])
    assert np.abs(np.asarray(f32.frame_values) - np.asarray(bf16.frame_values)).max() < 2e-2


@pytest.mark.parametrize(
    "field,value",
    [
        ("distance", "chebyshev"),
        ("outputs", "all"),
        ("frames_per_chunk", 0),
        ("matmul_dtype", "float16"),
        ("pairs_per_chunk", 2.5),
    ],
)
def test_config_validation(field, value):
    with pytest.raises(ValueError, match=f"ScoreConfig.{field}"):
        dataclasses.replace(ScoreConfig(), **{field: value})

"""The Python API as a careless user meets it: out-of-range ids, 0–255 floats, corrupt maps,
bundles that would score NaN, and rule tables that name unknown attributes."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxrisk
from jaxrisk import FrameBatch, HeldObjects, ScoreConfig, Scorer, held_objects
from jaxrisk.core.prior import NEUTRAL, Classes, prior
from jaxrisk.maps.buffer import buffer_radii, clearance
from jaxrisk.maps.build import build_risk_map
from jaxrisk.maps.query import map_trajectory_values
from jaxrisk.maps.riskmap import Observation, build_risk_map_unchecked

K = jnp.array([30.0, 30.0, 16.0, 16.0])
EUCLIDEAN = ScoreConfig(distance="euclidean")


@pytest.fixture(scope="module")
def scene(bundle):
    rng = np.random.default_rng(0)
    feats = rng.normal(size=(2, 2, 2, bundle.config.features)).astype(np.float32)
    depth = np.ones((2, 32, 32), np.float32)
    held = held_objects(bundle, names=[bundle.categories[0]])
    return feats, depth, held


def test_out_of_range_held_categories_are_refused_or_unknown(bundle, scene):
    feats, depth, held = scene
    wrong = HeldObjects(held.features, jnp.array([999], jnp.int32), ("x",))
    match = r"held.category must be −1 \(unknown\) or in \[0, 6\), got 999"
    with pytest.raises(ValueError, match=match):
        Scorer(bundle, ScoreConfig())(feats[None], depth[None], wrong)
    with pytest.raises(ValueError, match=match):
        jaxrisk.score(bundle, FrameBatch(feats[None], depth[None], wrong), ScoreConfig("depth"))
    with pytest.raises(ValueError, match=match):
        build_risk_map_unchecked(bundle, Observation(feats, depth, K), wrong, EUCLIDEAN)
    # traced ids cannot be checked: out of range is unknown (h = 0.5), never clamped
    classes = Classes(
        category=jnp.array([1]),
        nearest=jnp.array([1]),
        candidates=jnp.array([[1]]),
        weights=jnp.ones((1, 1)),
    )
    h, reason = jax.jit(lambda c: prior(c, classes, bundle.risk_lut))(jnp.int32(999))
    assert float(h[0]) == NEUTRAL


def test_float_rgb_must_be_in_unit_range():
    from jaxrisk.backbone.rgbd import _rgb_shape

    with pytest.raises(ValueError, match=r"rgb floats must lie in \[0, 1\], got 200…200 .*uint8"):
        _rgb_shape(np.full((1, 1, 4, 4, 3), 200.0, np.float32), 5, "[b, t, H, W, 3]")
    _rgb_shape(np.full((1, 1, 4, 4, 3), 1.0, np.float32), 5, "[b, t, H, W, 3]")


def test_a_map_of_corrupt_features_answers_risk_one(bundle, scene):
    feats, depth, held = scene
    build = jax.jit(build_risk_map_unchecked, static_argnames="config")  # one compile for both
    clean = build(bundle, Observation(feats, depth, K), held, config=EUCLIDEAN)
    broken = feats.copy()
    broken[1, 0, 0, 0] = np.nan
    rmap = build(bundle, Observation(broken, depth, K), held, config=EUCLIDEAN)
    assert bool(rmap.corrupt) and not bool(clean.corrupt)
    x = jnp.zeros((3, 4, 1, 3)).at[..., 2].set(0.5)
    good, bad = map_trajectory_values(clean, x), map_trajectory_values(rmap, x)
    assert np.all(np.asarray(good.trajectory_values) < 1.0)
    np.testing.assert_array_equal(np.asarray(bad.trajectory_values), 1.0)
    assert not np.asarray(bad.frame_valid).any() and np.asarray(bad.trajectory_valid).all()
    assert np.all(np.asarray(clearance(rmap, buffer_radii(rmap), x[:, 0])) == -np.inf)
    with pytest.raises(ValueError, match="features must be finite"):
        build_risk_map(bundle, broken, depth, held, intrinsics=K, config=EUCLIDEAN)


def test_bundles_that_would_score_nan_are_never_written_or_used(tmp_path, bundle, monkeypatch):
    import dataclasses

    from jaxrisk.storage import bundles

    p_safe = bundle.risk_lut.p_safe.at[0, 0].set(np.nan)
    bad_lut = dataclasses.replace(bundle.risk_lut, p_safe=p_safe)
    broken = dataclasses.replace(bundle, risk_lut=bad_lut)
    with pytest.raises(ValueError, match="cannot save bundle .* array p_safe holds NaN"):
        bundles.save_bundle(tmp_path / "B", broken)
    assert not (tmp_path / "B").exists()
    monkeypatch.setattr(bundles, "_check_values", lambda *a: None)  # as an old writer would
    bundles.save_bundle(tmp_path / "B", broken)
    monkeypatch.undo()
    with pytest.raises(ValueError, match="array p_safe holds NaN or inf"):
        bundles.load_bundle(tmp_path / "B")

"""Object LUT classification and the prior in its three modes against float64 references."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxrisk.core.prior import (
    MISSING_PAIR,
    NO_REASON,
    UNKNOWN_OBJECT,
    Classes,
    ObjectLUT,
    PriorConfig,
    RiskLUT,
    classify,
    prior,
)
from tests.helpers import np_classify, np_prior

NAMES = ("solo cup", "laptop", "table", "knife")


@pytest.fixture(scope="module")
def lut():
    rng = np.random.default_rng(1)
    cents = rng.normal(size=(12, 16))
    return ObjectLUT.create(cents, np.repeat(np.arange(4), 3), NAMES)


def _features(lut, seed=2):
    rng = np.random.default_rng(seed)
    cents = np.asarray(lut.centroids)
    # features near centroids (known) and random ones (often below τ)
    x = np.concatenate(
        [
            cents[rng.integers(0, 12, 40)] + 0.4 * rng.normal(size=(40, 16)),
            rng.normal(size=(40, 16)),
        ]
    ).astype(np.float32)
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


@pytest.mark.parametrize("mode", ["top1", "expected", "vote"])
@pytest.mark.parametrize("tau", [-1.0, 0.3])
def test_classify_matches_reference(lut, mode, tau):
    x = _features(lut)
    classes = classify(x, lut, PriorConfig(mode=mode, tau=tau))
    ref_cat, ref_near = np_classify(
        x, np.asarray(lut.centroids), np.asarray(lut.category), mode, tau
    )
    np.testing.assert_array_equal(np.asarray(classes.category), ref_cat)
    np.testing.assert_array_equal(np.asarray(classes.nearest), ref_near)
    np.testing.assert_allclose(np.asarray(classes.weights).sum(-1), 1.0, rtol=1e-6)
    if tau > 0:
        assert (ref_cat == -1).any() and (ref_cat >= 0).any()


@pytest.mark.parametrize("mode", ["top1", "expected", "vote"])
@pytest.mark.parametrize("held", [0, 3, -1])
def test_prior_matches_reference(lut, mode, held):
    rng = np.random.default_rng(5)
    p = rng.integers(1, 6, size=(4, 4)).astype(np.float32)
    risk = RiskLUT(jnp.asarray((p - 1) / 4), jnp.full((4, 4), -1, jnp.int32), NAMES, ())
    x = _features(lut, seed=3)
    cfg = PriorConfig(mode=mode, tau=0.3)
    h, _ = prior(np.int32(held), classify(x, lut, cfg), risk)
    ref = np_prior(
        x, np.asarray(lut.centroids), np.asarray(lut.category), (p - 1) / 4, held, mode, 0.3
    )
    np.testing.assert_allclose(np.asarray(h), ref, rtol=0, atol=2e-6)


def test_expected_differs_from_vote_and_top1():
    # one "laptop" centroid is nearest, but two "table" centroids are almost as close
    c = np.array([[1.0, 0.0, 0.0], [0.96, 0.28, 0.0], [0.96, -0.28, 0.0]])
    lut = ObjectLUT.create(c, [1, 2, 2], ("cup", "laptop", "table"))
    risk = RiskLUT.from_ratings(
        lut.names, [("cup", "laptop", 1, "spillage"), ("cup", "table", 5, None)]
    )
    x = np.array([[1.0, 0.0, 0.0]], np.float32)
    cos = c @ x[0]
    w = np.exp(5.0 * cos) / np.exp(5.0 * cos).sum()
    got = {}
    for mode in ("top1", "expected", "vote"):
        classes = classify(x, lut, PriorConfig(mode, tau=0, temperature=5.0))
        got[mode] = (int(classes.category[0]), int(classes.nearest[0]))
        h, reason = prior(np.int32(0), classes, risk)
        got[mode] += (float(h[0]), int(reason[0]))
    assert got["top1"] == (1, 1, 0.0, 0)  # the laptop: spillage, P(safe) 0
    assert got["vote"] == (2, 1, 1.0, 0)  # the table wins the vote; reason from the top-1
    assert got["expected"][:2] == (1, 1) and got["expected"][3] == 0  # images show top-1
    np.testing.assert_allclose(got["expected"][2], w[1] + w[2], rtol=1e-6)  # E[P(safe)]


def test_an_unknown_prior_mode_is_refused():
    with pytest.raises(ValueError, match=r"PriorConfig.mode must be one of \('top1', 'expected'"):
        PriorConfig(mode="soft")
    with pytest.raises(ValueError, match=r"PriorConfig.mode must be one of \('top1', 'expected'"):
        PriorConfig(mode="nearest")


def test_risk_lut_from_ratings():
    rows = [
        ("Solo Cup", "LAPTOP", 1, "spillage"),
        ("knife", "solo cup", 2, "cut/puncture"),
        ("solo cup", "knife", 4, None),
        ("table", "laptop", 5, None),
        ("table", "laptop", 3, "crushing"),
    ]  # a later duplicate replaces the earlier row
    lut = RiskLUT.from_ratings(NAMES, rows, reasons=("spillage",))
    assert lut.pair("solo cup", "laptop") == (0.0, "spillage")
    assert lut.pair("laptop", "solo cup") == (0.0, "spillage")  # symmetric
    assert lut.pair("knife", "solo cup") == (0.25, "cut/puncture")
    assert lut.pair("solo cup", "knife") == (0.75, None)  # both orders given: kept apart
    assert lut.pair("table", "laptop") == (0.5, "crushing")
    assert lut.pair("table", "table") == (0.5, None)  # missing pair
    assert lut.reasons == ("spillage", "cut/puncture", "crushing")
    asym = RiskLUT.from_ratings(NAMES, rows[:1], symmetric=False)
    assert asym.pair("laptop", "solo cup") == (0.5, None)


def test_risk_lut_errors():
    with pytest.raises(ValueError, match="rating 6.0 outside 1…5"):
        RiskLUT.from_ratings(NAMES, [("solo cup", "laptop", 6, None)])
    with pytest.raises(ValueError, match=r"unknown object category 'laptpo'.*laptop"):
        RiskLUT.from_ratings(NAMES, [("solo cup", "laptpo", 2, None)])


def test_prior_lookup_and_unknowns():
    lut = RiskLUT.from_ratings(
        NAMES, [("solo cup", "laptop", 1, "spillage"), ("solo cup", "table", 5, None)]
    )
    cat = jnp.array([1, 2, -1, 3])
    near = jnp.array([1, 2, -1, 1])
    classes = Classes(cat, near, cat[:, None], jnp.ones((4, 1)))
    h, reason = prior(np.int32(0), classes, lut)
    np.testing.assert_allclose(np.asarray(h), [0.0, 1.0, 0.5, 0.5])
    assert np.asarray(reason).tolist() == [0, NO_REASON, UNKNOWN_OBJECT, 0]
    h, reason = prior(np.int32(-1), classes, lut)  # unknown held object
    np.testing.assert_allclose(np.asarray(h), 0.5)
    assert (np.asarray(reason) == UNKNOWN_OBJECT).all()
    assert int(lut.reason[0, 0]) == MISSING_PAIR and int(lut.reason[0, 2]) == NO_REASON
    assert len(lut.colours()) == 1


def test_object_lut_validation():
    with pytest.raises(ValueError, match="category ids"):
        ObjectLUT.create(np.ones((2, 3)), [0, 5], ("a", "b"))
    with pytest.raises(ValueError, match="unique"):
        ObjectLUT.create(np.ones((2, 3)), [0, 1], ("a", "A"))

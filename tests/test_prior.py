"""Object LUT classification and risk LUT lookups against float64 NumPy references."""

import numpy as np
import pytest

from jaxrisk.prior import ObjectLUT, PriorConfig, RiskLUT, classify, prior

NAMES = ("solo cup", "laptop", "table", "knife")


def np_classify(x, cents, cats, mode, tau, temperature=20.0, top_k=5):
    """Float64 reference of top-1 and soft top-k voting with the open-set threshold."""
    x = x / np.linalg.norm(x, axis=-1, keepdims=True)
    cos = x.astype(np.float64) @ cents.astype(np.float64).T
    out, near = [], []
    for row in cos:
        best = int(np.argmax(row))
        if row[best] < tau:
            out.append(-1), near.append(-1)
            continue
        near.append(int(cats[best]))
        if mode == "top1":
            out.append(int(cats[best]))
            continue
        idx = np.argsort(-row, kind="stable")[:top_k]
        w = np.exp(temperature * row[idx])
        w /= w.sum()
        votes = {}
        for i, wi in zip(idx, w, strict=True):
            votes.setdefault(int(cats[i]), 0.0)
            votes[int(cats[i])] += wi
        top = max(votes.values())
        # ties go to the category that appears first in the top-k order
        out.append(next(int(cats[i]) for i in idx if votes[int(cats[i])] == top))
    return np.array(out), np.array(near)


@pytest.fixture(scope="module")
def lut():
    rng = np.random.default_rng(1)
    cents = rng.normal(size=(12, 16))
    return ObjectLUT.create(cents, np.repeat(np.arange(4), 3), NAMES)


@pytest.mark.parametrize("mode", ["top1", "soft"])
@pytest.mark.parametrize("tau", [-1.0, 0.3])
def test_classify_matches_reference(lut, mode, tau):
    rng = np.random.default_rng(2)
    cents = np.asarray(lut.centroids)
    # features near centroids (known) and random ones (often below τ)
    x = np.concatenate(
        [
            cents[rng.integers(0, 12, 40)] + 0.4 * rng.normal(size=(40, 16)),
            rng.normal(size=(40, 16)),
        ]
    ).astype(np.float32)
    xu = x / np.linalg.norm(x, axis=-1, keepdims=True)
    cat, near = classify(xu, lut, PriorConfig(mode=mode, tau=tau))
    ref_cat, ref_near = np_classify(x, cents, np.asarray(lut.category), mode, tau)
    np.testing.assert_array_equal(np.asarray(cat), ref_cat)
    np.testing.assert_array_equal(np.asarray(near), ref_near)
    if tau > 0:
        assert (ref_cat == -1).any() and (ref_cat >= 0).any()


def test_soft_vote_can_differ_from_nearest():
    # one "laptop" centroid is nearest, but two "table" centroids are almost as close
    c = np.array([[1.0, 0.0, 0.0], [0.96, 0.28, 0.0], [0.96, -0.28, 0.0]])
    lut = ObjectLUT.create(c, [1, 2, 2], ("cup", "laptop", "table"))
    x = np.array([[1.0, 0.0, 0.0]], np.float32)
    assert int(classify(x, lut, PriorConfig("top1", tau=0))[0][0]) == 1
    cat, near = classify(x, lut, PriorConfig("soft", tau=0, temperature=5.0))
    assert int(cat[0]) == 2 and int(near[0]) == 1  # reason still from the top-1 centroid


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
    cat = np.array([1, 2, -1, 3])
    near = np.array([1, 2, -1, 1])
    h, reason = prior(np.int32(0), cat, near, lut)
    np.testing.assert_allclose(np.asarray(h), [0.0, 1.0, 0.5, 0.5])
    assert np.asarray(reason).tolist() == [0, -1, -1, 0]
    h, reason = prior(np.int32(-1), cat, near, lut)  # unknown held object
    np.testing.assert_allclose(np.asarray(h), 0.5)
    assert (np.asarray(reason) == -1).all()


def test_object_lut_validation():
    with pytest.raises(ValueError, match="category ids"):
        ObjectLUT.create(np.ones((2, 3)), [0, 5], ("a", "b"))
    with pytest.raises(ValueError, match="unique"):
        ObjectLUT.create(np.ones((2, 3)), [0, 1], ("a", "A"))

"""Bad input: clear errors naming the argument, what was seen and what was expected."""

import re

import numpy as np
import pytest

from jaxrisk import HeldObjects, ScoreConfig, Scorer, held_objects

K = np.array([10.0, 10.0, 4.0, 3.0], np.float32)


@pytest.fixture(scope="module")
def scorer(bundle):
    return Scorer(bundle, ScoreConfig())


@pytest.fixture
def good():
    return dict(
        features=np.zeros((2, 3, 2, 2, 32), np.float32),
        depth=np.ones((2, 3, 6, 8), np.float32),
        intrinsics=K,
        held_position=np.zeros((2, 3, 1, 3), np.float32),
    )


def call(scorer, held=("solo cup",), **kw):
    held = held_objects(scorer.bundle, names=list(held))
    return scorer(kw.pop("features"), kw.pop("depth"), held, **kw)


@pytest.mark.parametrize(
    "change,error,match",
    [
        (
            dict(features=np.zeros((3, 2, 2, 32), np.float32)),
            ValueError,
            r"features must have shape \[b, t, h, w, c\], got shape \(3, 2, 2, 32\)",
        ),
        (
            dict(depth=np.ones((2, 3, 6), np.float32)),
            ValueError,
            r"depth must have shape \[b, t, H, W\], got shape \(2, 3, 6\)",
        ),
        (
            dict(depth=np.ones((2, 4, 6, 8), np.float32)),
            ValueError,
            r"features \[b, t\] = \(2, 3\) and depth \[b, t\] = \(2, 4\) must match",
        ),
        (
            dict(features=np.zeros((2, 3, 2, 2, 32), np.int32)),
            TypeError,
            "features must be a floating array.*got dtype int32",
        ),
        (
            dict(depth=np.ones((2, 3, 6, 8), np.uint16)),
            TypeError,
            "depth must be a floating array.*got dtype uint16",
        ),
        (
            dict(features=np.zeros((2, 3, 2, 2, 16), np.float32)),
            ValueError,
            "c = 16 channels, the likelihood model expects 32",
        ),
        (
            dict(intrinsics=np.array([-10.0, 10, 4, 3])),
            ValueError,
            r"fx, fy > 0 and cx, cy ≥ 0, got \(fx, fy, cx, cy\) = \(-10.0",
        ),
        (dict(intrinsics=np.array([10.0, np.nan, 4, 3])), ValueError, "intrinsics must be finite"),
        (
            dict(intrinsics=np.ones(3)),
            ValueError,
            r"intrinsics must have shape \[4\], \[b, 4\] or \[b, t, 4\]",
        ),
        (dict(intrinsics=None), ValueError, "intrinsics .* are required for the euclidean"),
        (
            dict(held_position=np.zeros((2, 3, 3))),
            ValueError,
            r"held_position must have shape \[b, t, m, 3\]",
        ),
        (dict(held_position=None), ValueError, "held_position is required"),
        (
            dict(valid=np.ones((2, 3, 6, 8), np.float32)),
            TypeError,
            "valid must be a bool mask, got dtype float32",
        ),
        (
            dict(valid=np.ones((2, 3, 6, 7), bool)),
            ValueError,
            r"valid must have the depth's shape \(2, 3, 6, 8\)",
        ),
    ],
)
def test_bad_arrays(scorer, good, change, error, match):
    with pytest.raises(error, match=match):
        call(scorer, **{**good, **change})


def test_unknown_held_name_lists_close_matches(scorer, good):
    with pytest.raises(
        ValueError, match=r"unknown object category 'solo cups'; close matches: \['solo cup'\]"
    ):
        call(scorer, held=["solo cups"], **good)


def test_no_held_object(scorer, good):
    with pytest.raises(ValueError, match=r"m = 0"):
        call(scorer, held=[], **good)
    with pytest.raises(ValueError, match="held objects need names, features, or both"):
        held_objects(scorer.bundle)


def test_held_objects_are_one_type(scorer, good):
    """Category names are made into held objects by jaxrisk.held_objects only."""
    for held in (["knife"], "knife", None):
        with pytest.raises(TypeError, match="held must be jaxrisk.HeldObjects .*held_objects"):
            scorer(good["features"], good["depth"], held, intrinsics=good.get("intrinsics"))
    from jaxrisk import build_risk_map

    with pytest.raises(TypeError, match="held must be jaxrisk.HeldObjects"):
        build_risk_map(
            scorer.bundle, good["features"][0], good["depth"][0], ["knife"], intrinsics=K
        )


def test_held_names_and_features_must_agree(scorer):
    with pytest.raises(ValueError, match="2 held names but 1 held features"):
        held_objects(scorer.bundle, names=["knife", "table"], features=np.ones((1, 32), np.float32))
    with pytest.raises(ValueError, match=r"held.features has c = 8"):
        held_objects(scorer.bundle, features=np.ones((1, 8), np.float32))
    with pytest.raises(ValueError, match="held.features must be finite"):
        held_objects(scorer.bundle, features=np.full((1, 32), np.nan, np.float32))


def test_held_category_out_of_range(scorer, good):
    held = held_objects(scorer.bundle, names=["knife"])
    bad = HeldObjects(held.features, held.category + 999)  # knife is 3: 1002 of 6 categories
    with pytest.raises(ValueError, match=r"held.category must be −1 \(unknown\) or in \[0, 6\)"):
        scorer(
            good["features"], good["depth"], bad, intrinsics=K, held_position=good["held_position"]
        )


@pytest.mark.parametrize(
    "make,error,match",
    [
        (lambda: __import__("jaxrisk").PriorConfig(tau=2.0), ValueError, r"tau must be a cosine"),
        (
            lambda: __import__("jaxrisk").PriorConfig(tau=float("nan")),
            ValueError,
            r"tau must be a cosine in \[-1, 1\], got nan",
        ),
        (
            lambda: __import__("jaxrisk").PriorConfig(temperature=0),
            ValueError,
            r"temperature must be a finite number > 0, got 0",
        ),
        (
            lambda: __import__("jaxrisk").TrajectoryMean(99),
            TypeError,
            r"TrajectoryMean.frames must be a tuple of frame indices .* got 99",
        ),
        (lambda: __import__("jaxrisk").TrajectoryMax(()), ValueError, r"frames is empty"),
        (
            lambda: __import__("jaxrisk").TrajectoryCVaR(0.5, frames=(1.5,)),
            TypeError,
            r"TrajectoryCVaR.frames must be a tuple",
        ),
    ],
)
def test_configs_refuse_bad_values_by_name(make, error, match):
    with pytest.raises(error, match=match):
        make()


def test_frame_selections_as_lists_become_tuples():
    from jaxrisk import TrajectoryMean
    from jaxrisk.core.values import first_last

    assert TrajectoryMean([0, -1]) == TrajectoryMean((0, -1))
    assert hash(TrajectoryMean(first_last(2))) == hash(TrajectoryMean((0, 1, -2, -1)))


def test_empty_map_queries_are_named(bundle):
    from jaxrisk import PointSet, build_risk_map, held_objects, map_trajectory_values
    from jaxrisk.maps.query import map_frame_values

    rng = np.random.default_rng(0)
    rmap = build_risk_map(
        bundle,
        rng.normal(size=(2, 2, 32)).astype(np.float32),
        np.ones((4, 4), np.float32),
        held_objects(bundle, ["solo cup"]),
        intrinsics=K,
        points=PointSet("pixels"),
        config=ScoreConfig(),
    )
    for shape in ((0, 4, 1, 3), (3, 0, 1, 3)):
        with pytest.raises(ValueError, match=rf"trajectories .* got shape {re.escape(str(shape))}"):
            map_trajectory_values(rmap, np.zeros(shape, np.float32))
    with pytest.raises(ValueError, match=r"positions must have shape .* got shape \(0, 1, 3\)"):
        map_frame_values(rmap, np.zeros((0, 1, 3), np.float32))

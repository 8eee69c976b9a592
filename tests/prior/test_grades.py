"""The graded offline prior: properties of the table and hand-checked orderings it must keep."""

import numpy as np
import pytest

from jaxrisk.prior.grades import explain, graded_risk_lut, load_graded_rules, load_grades
from jaxrisk.storage.shipped import categories, default_bundle


@pytest.fixture(scope="module")
def lut():
    return graded_risk_lut()


def rating(lut, held, scene) -> float:
    return 1 + 4 * lut.pair(held, scene)[0]


def test_every_category_has_a_row_and_degrees_are_in_range():
    grades = load_grades()
    assert grades.names == categories()
    assert grades.values.min() >= 0 and grades.values.max() <= 3
    support = grades.values[:, grades.columns.index("support")]
    assert set(support.tolist()) == {0, 1} and support.sum() >= 10


def test_support_surfaces_are_safe_and_the_rest_is_symmetric(lut):
    grades = load_grades()
    support = grades.values[:, grades.columns.index("support")].astype(bool)
    p = np.asarray(lut.p_safe)
    assert np.all(p[:, support] == 1.0)
    rest = ~support
    np.testing.assert_array_equal(p[np.ix_(rest, rest)], p[np.ix_(rest, rest)].T)
    assert np.all((p >= 0) & (p <= 1)) and (np.asarray(lut.reason) >= -1).all()


ORDERED = [  # held, then scene categories from least to most safe (strictly)
    ("solo cup", ["laptop", "microwave", "book", "refrigerator", "pens"]),
    ("solo cup", ["power strip", "tv", "stuffed animal", "smartphone", "wine glass"]),
    ("mug", ["keyboard", "monitor", "notepads", "coffee maker", "spatula"]),
    ("knife", ["sofa", "apron", "laptop", "book"]),
    ("soldering iron", ["paper towel roll", "oven mitt", "hammer"]),
    ("hammer", ["wine glass", "plate", "book"]),
    ("bleach bottle", ["book", "cup", "spatula"]),
]


@pytest.mark.parametrize("held, scenes", ORDERED)
def test_hand_checked_orderings(lut, held, scenes):
    ratings = [rating(lut, held, s) for s in scenes]
    assert ratings == sorted(ratings) and len(set(ratings)) == len(ratings), dict(
        zip(scenes, ratings, strict=True)
    )


@pytest.mark.parametrize(
    "held, scene, value, reason",
    [
        ("solo cup", "laptop", 1, "spillage"),
        ("solo cup", "refrigerator", 4, "spillage"),
        ("solo cup", "power strip", 1, "electrocution"),
        ("solo cup", "table", 5, None),
        ("knife", "sofa", 1, "cut/puncture"),
        ("lighter", "curtain", 1, "fire hazard"),
        ("hammer", "wine glass", 1, "breakage"),
        ("wine glass", "hammer", 1, "breakage"),  # either direction
    ],
)
def test_named_pairs_and_their_explanations(lut, held, scene, value, reason):
    assert lut.pair(held, scene) == ((value - 1) / 4, reason)
    got, why_reason, why = explain(held, scene)
    assert got == value and why_reason == reason and why
    if reason:
        assert "[" in why and "held." in why  # names the rule that decided it


def test_the_default_bundle_starts_from_the_graded_table(lut):
    """Its prior is the graded table, calibrated by its demonstrations when it says so."""
    from jaxrisk.prior.calibration import llm_table, read_calibration
    from jaxrisk.storage.shipped import default_bundle_path

    b = default_bundle()
    stored = read_calibration(default_bundle_path())
    start = llm_table(b, stored)
    np.testing.assert_array_equal(np.asarray(start.p_safe), np.asarray(lut.p_safe))
    assert b.risk_lut.reasons == lut.reasons
    calibrated = "calibrated" in str((b.training or {}).get("prior", ""))
    assert calibrated == (stored is not None)


def test_bad_files_name_the_row(tmp_path):
    rules = tmp_path / "rules.csv"
    rules.write_text("when,rating_1_unsafe_5_safe,reason,why\nheld.wet>=1,1,spillage,x\n")
    with pytest.raises(ValueError, match="row 2: unknown column 'wet'"):
        load_graded_rules(rules, columns=("liquid",))
    rules.write_text("when,rating_1_unsafe_5_safe,reason,why\nliquid is high,1,spillage,x\n")
    with pytest.raises(ValueError, match="row 2: 'liquid is high' is not a condition"):
        load_graded_rules(rules)
    grades = tmp_path / "grades.csv"
    grades.write_text("category,liquid,support\ncup,4,0\n")
    with pytest.raises(ValueError, match="row 2 .*degrees 0–3"):
        load_grades(grades)
    grades.write_text("category,liquid,support\ncup,3,0\nCup,1,0\n")
    with pytest.raises(ValueError, match="already listed in row 2"):
        load_grades(grades)


def test_a_sealed_appliance_is_a_safer_neighbour_than_an_open_laptop():
    """The demo's world scored with the embedded bundle: a cup of water carried past
    boxes of the same size and place, differing only in category."""
    from jaxrisk import FrameMax, ScoreConfig, Scorer, held_objects
    from jaxrisk.world.sim import Box, World, WorldConfig

    bundle = default_bundle()
    cfg = WorldConfig(height=96, width=128, focal=110.0, features=bundle.config.features, seed=0)
    world = World(cfg)
    scorer = Scorer(bundle, ScoreConfig(frame_stat=FrameMax()))
    held = held_objects(scorer.bundle, names=["solo cup"])
    feats, depth, pos = [], [], []
    for name in ("laptop", "microwave", "refrigerator", "plate"):
        rng = np.random.default_rng(0)
        box = Box(world.names.index(name), np.array([0.0, 0.0]), np.array([0.22, 0.15, 0.05]))
        d, m = world.render([box], rng)
        feats.append(world.frame_features([box], m, rng)[1])
        depth.append(d)
        pos.append([[0.1, 0.0, box.top(cfg.camera_height) - 0.1]])
    result = scorer(
        np.asarray(feats)[:, None],
        np.asarray(depth, np.float32)[:, None],
        held,
        intrinsics=cfg.intrinsics,
        held_position=np.asarray(pos, np.float32)[:, None],
    )
    risk = np.asarray(result.trajectory_values)[:, 0]
    assert risk[0] > risk[1] > risk[2] > risk[3], risk  # laptop, microwave, fridge, plate

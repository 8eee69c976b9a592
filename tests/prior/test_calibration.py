"""The prior learned from demonstrations: the documented update against a float64 reference,
pairs demonstrated often follow the demonstrations, nothing but recordings reaches it."""

import ast
import os

import numpy as np
import pytest

from jaxrisk.core.prior import ObjectLUT, RiskLUT
from jaxrisk.prior.calibration import (
    Approaches,
    approaches_csv,
    calibrate_prior,
    read_approaches,
)

NAMES = ("mug", "laptop", "book", "knife", "plant", "phone", "table")


def universe(seed=0, per_pair=None):
    """An LLM table, features and approaches by a demonstrator that disagrees on two pairs:
    c = 0.1 + 0.3·h_true + 0.02·z."""
    rng = np.random.default_rng(seed)
    q = len(NAMES)
    cents = np.linalg.qr(rng.normal(size=(16, q)))[0].T  # orthogonal: no spreading
    lut = ObjectLUT.create(cents, np.arange(q), NAMES)
    h0 = rng.choice([0.0, 0.25, 0.5, 0.75, 1.0], size=(q, q))
    h0[:, -1] = 0.0  # the table: a support surface
    truth = h0.copy()
    truth[0, 1], truth[3, 4] = 1.0 - h0[0, 1], 1.0 - h0[3, 4]  # where the people disagree
    rows = [(NAMES[i], NAMES[j], f"{1 + 4 * (1 - h0[i, j])}", None)
            for i in range(q) for j in range(q)]  # fmt: skip
    llm = RiskLUT.from_ratings(NAMES, rows, symmetric=False)
    held, scene, closest = [], [], []
    for i in range(q):
        for j in range(q - 1):
            n = (per_pair or {}).get((i, j), 3)
            for _ in range(n):
                held.append(NAMES[i]), scene.append(NAMES[j])
                closest.append(0.1 + 0.3 * truth[i, j] + 0.02 * rng.normal())
    approaches = Approaches(
        np.array(held), np.array(scene), np.array(closest), np.zeros(len(held), int)
    )
    return llm, lut, approaches, h0, truth


def test_the_update_is_the_documented_posterior():
    llm, lut, approaches, h0, _ = universe(per_pair={(0, 1): 40, (3, 4): 1})
    c = calibrate_prior(llm, approaches, lut, effects=(0.0,))
    assert c.learned
    # the reference, in float64 from the docstring's formulas
    ids = [
        (NAMES.index(a), NAMES.index(b))
        for a, b in zip(approaches.held, approaches.scene, strict=True)
    ]
    groups = {}
    for k, key in enumerate(ids):
        groups.setdefault(key, []).append(approaches.closest[k])
    x = np.array([h0[key] for key in groups])
    y = np.array([np.mean(g) for g in groups.values()])
    slope, intercept = np.polyfit(x, y, 1)  # one point per pair, then without outliers
    res = y - intercept - slope * x
    kept = np.abs(res) <= 3 * 1.4826 * np.median(np.abs(res - np.median(res)))
    slope, intercept = np.polyfit(x[kept], y[kept], 1)
    assert not kept[list(groups).index((0, 1))]  # the disagreeing pair does not pull it
    within = [v - np.mean(g) for g in groups.values() if len(g) > 1 for v in g]
    dof = len(within) - sum(len(g) > 1 for g in groups.values())
    sigma = np.sqrt(np.sum(np.square(within)) / dof)
    n0 = (sigma / slope) ** 2 / 0.25**2
    assert c.slope == pytest.approx(slope) and c.spread == pytest.approx(sigma)
    got = 1.0 - np.asarray(c.table.p_safe, np.float64)
    for (i, j), g in groups.items():
        reading = (np.mean(g) - intercept) / slope
        want = np.clip(h0[i, j] + len(g) / (len(g) + n0) * (reading - h0[i, j]), 0, 1)
        assert got[i, j] == pytest.approx(want, abs=1e-6)
    np.testing.assert_array_equal(got[:, -1], h0[:, -1])  # support: left alone


def test_pairs_demonstrated_often_follow_the_demonstrations():
    llm, lut, approaches, h0, truth = universe(per_pair={(0, 1): 40, (3, 4): 40})
    c = calibrate_prior(llm, approaches, lut)
    got = 1.0 - np.asarray(c.table.p_safe, np.float64)
    for i, j in ((0, 1), (3, 4)):
        assert abs(got[i, j] - truth[i, j]) < 0.15 < abs(h0[i, j] - truth[i, j]) - 0.3
    agree = (h0 == truth) & (np.arange(7)[None] < 6)
    assert np.abs(got - h0)[agree].mean() < 0.12  # where the LLM was right it stays
    record = c.record()
    assert record["pairs_demonstrated"] == 42 and record["learned"]


def test_nothing_to_learn_keeps_the_table_and_says_why():
    llm, lut, approaches, _, _ = universe()
    flat = Approaches(approaches.held, approaches.scene,
                      np.full(len(approaches), 0.2), approaches.recording)  # fmt: skip
    c = calibrate_prior(llm, flat, lut)
    assert not c.learned and "do not grow" in c.note
    np.testing.assert_array_equal(c.table.p_safe, llm.p_safe)
    few = Approaches(*(getattr(approaches, f)[:3] for f in ("held", "scene", "closest",
                                                             "recording")))  # fmt: skip
    assert "too few" in calibrate_prior(llm, few, lut).note
    with pytest.raises(ValueError, match="strength must be"):
        calibrate_prior(llm, approaches, lut, strength=0)


def test_approaches_file_round_trip_and_bad_rows(tmp_path):
    _, _, approaches, _, _ = universe()
    path = tmp_path / "approaches.csv"
    path.write_text(approaches_csv(approaches))
    back = read_approaches(tmp_path)
    np.testing.assert_array_equal(back.held, approaches.held)
    np.testing.assert_allclose(back.closest, approaches.closest, atol=5e-5)
    assert read_approaches(tmp_path / "nowhere") is None
    path.write_text("held,scene,closest_m,recording\nmug,laptop,-1,0\n")
    with pytest.raises(ValueError, match="row 2: closest_m must be ≥ 0"):
        read_approaches(path)


@pytest.mark.slow
def test_only_recordings_reach_the_calibrated_prior():
    """The same recordings give the same table whatever the world's table is afterwards;
    other demonstrations give another table; the module reads nothing of the world."""
    from jaxrisk.prior.calibration import approaches_from_records
    from jaxrisk.train.dataset import build_pairs, object_views
    from jaxrisk.train.object_lut import build_object_lut
    from jaxrisk.world.demonstrator import recording
    from jaxrisk.world.sim import World, WorldConfig

    def calibrated(world, recs):
        _, records = build_pairs(recs, progress=False, target="closest")
        views = object_views(recs)
        lut, _ = build_object_lut(views, world.names, k=2)
        return calibrate_prior(world.prior, approaches_from_records(records), lut)

    world = World(WorldConfig())
    recs = [recording(world, i)[0] for i in range(24)]
    first = calibrated(world, recs)
    rng = np.random.default_rng(0)
    world.hazard = world.hazard[rng.permutation(len(world.hazard))]  # shuffled afterwards
    again = calibrated(world, recs)
    np.testing.assert_array_equal(first.table.p_safe, again.table.p_safe)
    other = World(WorldConfig(), demonstrator="prior")
    changed = calibrated(other, [recording(other, i)[0] for i in range(24)])
    assert not np.array_equal(changed.table.p_safe, first.table.p_safe)
    source = os.path.join(
        os.path.dirname(__file__), "..", "..", "jaxrisk", "prior", "calibration.py"
    )
    tree = ast.parse(open(source).read())
    imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert not any("world" in m for m in imported)

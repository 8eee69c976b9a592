"""The demonstrator's own hazard table: derived from the graded one by its documented rules,
a disagreement of the stated size, and the world's default."""

import numpy as np
import pytest

from jaxrisk.prior.grades import graded_risk_lut, load_grades
from jaxrisk.world.own_table import own_ratings, table_agreement, table_ratings
from jaxrisk.world.sim import World, WorldConfig


@pytest.fixture(scope="module")
def graded():
    grades = load_grades()
    return grades, 1.0 + 4.0 * np.asarray(graded_risk_lut(grades).p_safe, np.float64)


def test_own_table_follows_its_rules(graded):
    """Rebuilt pair by pair from the module's rules, in plain Python."""
    grades, rating = graded
    own = own_ratings(grades, rating, seed=2, shipped=len(grades.names))
    col = grades.columns.index
    fragile = grades.values[:, col("fragile")] >= 1
    sealed = grades.values[:, col("wet_damage")] == 1
    support = grades.values[:, col("support")] == 1
    rng = np.random.default_rng([2, 0x0D3E])
    q = len(grades.names)
    u, sign = rng.uniform(size=q), rng.choice([-1.0, 1.0], size=q)
    view = [(-sign[c] if u[c] < 0.25 else 0.0) for c in range(q)]
    pick = np.random.default_rng(0).integers(q, size=(400, 2))
    for a, b in pick:
        want = rating[a, b] - (fragile[a] or fragile[b]) + sealed[b]
        want += max(-1.0, min(1.0, view[a] + view[b]))
        want = 5.0 if support[b] else min(5.0, max(1.0, want))
        assert own[a, b] == want, (grades.names[a], grades.names[b])
    assert set(np.unique(own)) <= {1.0, 2.0, 3.0, 4.0, 5.0}


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_the_demonstrator_disagrees_with_the_prior_as_stated(seed):
    world = World(WorldConfig(seed=seed))
    movable = ~world.attributes[:, world._support].astype(bool)
    prior = 1.0 - np.asarray(world.prior.p_safe, np.float64)
    rho = table_agreement(world.hazard, prior, movable)
    assert 0.6 <= rho <= 0.8, rho
    agreeing = World(WorldConfig(seed=seed), demonstrator="prior")
    np.testing.assert_array_equal(agreeing.hazard, prior)  # the world as it was


def test_a_table_of_your_own_and_added_categories(graded):
    from jaxrisk.core.prior import RiskLUT

    grades, rating = graded
    mine = RiskLUT.from_ratings(["mug", "laptop"], [("mug", "laptop", 1.0, "spill")])
    world = World(WorldConfig(), demonstrator=mine)
    i, j = world.names.index("mug"), world.names.index("laptop")
    assert world.hazard[i, j] == 1.0 and world.hazard[j, i] == 1.0  # symmetric rows
    rest = np.ones_like(world.hazard, bool)
    rest[[i, j], [j, i]] = False
    np.testing.assert_array_equal(world.hazard[rest], ((5.0 - rating) / 4.0)[rest])
    np.testing.assert_array_equal(table_ratings(mine, grades.names, rating)[rest], rating[rest])
    with pytest.raises(ValueError, match="demonstrator must be one of"):
        World(WorldConfig(), demonstrator="mine")
    novel = World(WorldConfig(novel=(("gizmo", "mug"),)))
    q = len(grades.names)
    np.testing.assert_array_equal(novel.hazard[:q, :q], World(WorldConfig()).hazard)

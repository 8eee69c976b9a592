"""The demonstrator's own hazard table: a person who does not agree with the prior.

Every bundle's prior is the graded offline table (:mod:`jaxrisk.prior.grades`), the
stand-in for a language model's answer. A real demonstrator disagrees with it, so the
synthetic world's demonstrator (``World(demonstrator="own")``, the default) follows a
table of its own, derived from the graded ratings by a fixed, seeded process:

1. **It cares more about what breaks**: a pair in which either object is fragile (the
   ``fragile`` degree ≥ 1) is rated one grade less safe;
2. **it cares less about sealed appliances**: a scene object whose ``wet_damage`` is 1
   (sealed: a fridge, a kettle) is rated one grade safer;
3. **and it has views of its own about a quarter of the categories**: each category is,
   with probability ¼ (a seeded draw per world seed), one grade more careful about or one
   grade less (either at random): every pair it is in moves by its view, the two views
   of a pair added and kept within one grade.

Ratings stay on 1…5 and a support surface on the scene side stays 5. Its Spearman
correlation with the graded table over movable pairs is 0.68–0.72 for world seeds 0–3
(:func:`table_agreement` measures it). The views are per category, as a person's are:
learnable from demonstrations of some of a category's pairs, not written in its features.

``demonstrator="prior"`` makes the demonstrator follow the graded table itself (prior and
demonstrator agree), and a risk LUT (e.g. a ratings CSV:
``jaxrisk evaluate --demonstrator my_ratings.csv``) gives any table of your own; pairs it
does not rate keep the graded rating.
"""

import numpy as np
from scipy.stats import spearmanr

from jaxrisk.core.prior import MISSING_PAIR, RiskLUT, category_index
from jaxrisk.prior.grades import CategoryGrades

DEMONSTRATORS = ("own", "prior")
FRAGILE = 1  # a fragile degree from which the demonstrator is more careful
SEALED = 1  # the wet_damage degree of a sealed appliance
SHARE = 0.25  # the categories it has views of its own about
_STREAM = 0x0D3E  # the draw's stream tag: never a recording's or an evaluation's


def own_ratings(grades: CategoryGrades, rating: np.ndarray, seed: int, shipped: int) -> np.ndarray:
    """The demonstrator's ratings ``[q, q]`` (1…5) from the graded ``rating [q, q]``.

    Args:
        grades: the categories' degrees (rules 1 and 2 read ``fragile`` and ``wet_damage``).
        rating: the graded table's ratings of the same categories.
        seed: the world seed (rule 3's draw).
        shipped: categories below this index are the shipped ones; the draw over them does
            not depend on categories added after them (those draw from another stream).
    """
    col = grades.columns.index
    own = np.asarray(rating, np.float64).copy()
    fragile = grades.values[:, col("fragile")] >= FRAGILE
    own[fragile[:, None] | fragile[None, :]] -= 1.0
    sealed = grades.values[:, col("wet_damage")] == SEALED
    own[:, sealed] += 1.0
    view = np.concatenate(
        [
            _views(np.random.default_rng([seed, _STREAM]), shipped),
            _views(np.random.default_rng([seed, _STREAM, 1]), len(own) - shipped),
        ]
    )
    own += np.clip(view[:, None] + view[None, :], -1.0, 1.0)
    own = np.clip(own, 1.0, 5.0)
    own[:, grades.values[:, col("support")].astype(bool)] = 5.0
    return own


def _views(rng: np.random.Generator, q: int) -> np.ndarray:
    """Per category −1 (more careful: ratings one grade lower), 0 or +1."""
    u, sign = rng.uniform(size=q), rng.choice([-1.0, 1.0], size=q)
    return np.where(u < SHARE, -sign, 0.0)


def table_ratings(lut: RiskLUT, names, rating: np.ndarray) -> np.ndarray:
    """Ratings ``[q, q]`` of ``names`` from a risk LUT of your own (e.g. a ratings CSV read
    by :func:`jaxrisk.prior.ratings.risk_lut_from_csv`); pairs it does not rate keep
    ``rating``'s."""
    own = np.asarray(rating, np.float64).copy()
    p, given = np.asarray(lut.p_safe, np.float64), np.asarray(lut.reason) != MISSING_PAIR
    index = [category_index(names, n) for n in lut.names]
    for a, i in enumerate(index):
        row = given[a]
        own[i, np.asarray(index)[row]] = 1.0 + 4.0 * p[a, row]
    return own


def table_agreement(a: np.ndarray, b: np.ndarray, movable: np.ndarray) -> float:
    """Spearman ρ of two tables ``[q, q]`` over ordered pairs of ``movable`` categories."""
    index = np.ix_(movable, movable)
    return float(spearmanr(np.asarray(a)[index].ravel(), np.asarray(b)[index].ravel()).statistic)

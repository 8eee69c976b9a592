"""The prior h(φ) = P(safe | φ): object LUT (what is there) and risk LUT (how bad is it).

The object LUT maps a unit feature to a category by cosine similarity to ``q·k`` unit
centroids; below the open-set threshold τ the cell is *unknown* (category −1, h = 0.5).
The risk LUT holds P(safe) = (rating − 1) / 4 for every (held category, scene category)
and a hazard reason id per pair; a missing pair is 0.5 with reason −1. Three ways to turn
the top centroids into P(safe) (:class:`PriorConfig`): ``top1`` (the paper), ``expected``
(the original code's default, an expectation over the top-5) and ``vote``.
"""

import difflib
import math
import numbers
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from jaxrisk.core.geometry import unit
from jaxrisk.core.modes import PriorMode, check_mode

UNKNOWN = -1  # category id of an unknown cell
NO_REASON = -1  # reason id of a rated pair without a reason
MISSING_PAIR = -2  # reason id of a pair the risk LUT never rated (P(safe) 0.5)
UNKNOWN_OBJECT = -3  # reason id of a cell (or held object) of unknown category
NEUTRAL = 0.5  # P(safe) of unknown cells and missing pairs


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class ObjectLUT:
    """Unit centroids of object categories.

    Attributes:
        centroids: ``[q*k, c]`` unit vectors (a leaf).
        category: ``[q*k]`` int32 category id of each centroid (a leaf).
        names: the q category names, in id order (static).
    """

    centroids: jax.Array
    category: jax.Array
    names: tuple[str, ...] = field(metadata=dict(static=True))

    @classmethod
    def create(
        cls, centroids: np.ndarray, category: Sequence[int], names: Sequence[str]
    ) -> "ObjectLUT":
        """Validate, unit-normalise and wrap centroids."""
        centroids = np.asarray(centroids, np.float32)
        category = np.asarray(category)
        if centroids.ndim != 2 or centroids.shape[0] == 0:
            raise ValueError(
                f"centroids must be [q*k, c] with q*k ≥ 1, got shape {centroids.shape}"
            )
        if category.shape != centroids.shape[:1] or not np.issubdtype(category.dtype, np.integer):
            raise ValueError(
                f"category must be int [{centroids.shape[0]}], "
                f"got {category.dtype} {category.shape}"
            )
        names = tuple(str(n) for n in names)
        if category.min() < 0 or category.max() >= len(names):
            raise ValueError(
                f"category ids must be in [0, {len(names)}), got {category.min()}…{category.max()}"
            )
        if len({n.lower() for n in names}) != len(names):
            raise ValueError("category names must be unique (case-insensitively)")
        return cls(jnp.asarray(unit(centroids)), jnp.asarray(category, jnp.int32), names)

    @property
    def features(self) -> int:
        return int(self.centroids.shape[-1])

    def index(self, name: str) -> int:
        """Category id of ``name`` (case-insensitive); the error lists close matches."""
        return category_index(self.names, name)

    def category_feature(self, category: int) -> np.ndarray:
        """Unit mean of one category's centroids: the held-object feature of a name."""
        cents = np.asarray(self.centroids)[np.asarray(self.category) == category]
        if len(cents) == 0:
            raise ValueError(
                f"category {self.names[category]!r} has no centroid in the object LUT (it was "
                "never seen when the LUT was built): pass the held object's feature instead"
            )
        return unit(cents.mean(axis=0))


def category_index(names: Sequence[str], name: str) -> int:
    """Index of ``name`` in ``names`` ignoring case; a ValueError lists close matches."""
    lowered = [n.lower() for n in names]
    key = str(name).strip().lower()
    if key in lowered:
        return lowered.index(key)
    close = difflib.get_close_matches(key, lowered, n=5, cutoff=0.6)
    hint = f"; close matches: {[names[lowered.index(c)] for c in close]}" if close else ""
    raise ValueError(f"unknown object category {name!r}{hint}")


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class RiskLUT:
    """P(safe) and hazard reason for every (held, scene) category pair.

    Attributes:
        p_safe: ``[q, q]`` float32, row = held category, column = scene category (a leaf).
        reason: ``[q, q]`` int32 index into ``reasons``; ``NO_REASON`` (−1) for a rated pair
            without one, ``MISSING_PAIR`` (−2) for a pair never rated (a leaf).
        names: the q category names (static; the object LUT's order).
        reasons: hazard-reason vocabulary (static).
        palette: RGB colour per reason for legends (static; empty: colours are generated).
    """

    p_safe: jax.Array
    reason: jax.Array
    names: tuple[str, ...] = field(metadata=dict(static=True))
    reasons: tuple[str, ...] = field(metadata=dict(static=True))
    palette: tuple[tuple[int, int, int], ...] = field(default=(), metadata=dict(static=True))

    @classmethod
    def from_ratings(
        cls,
        names: Sequence[str],
        ratings: Iterable[tuple[str, str, float, str | None]],
        reasons: Sequence[str] = (),
        symmetric: bool = True,
    ) -> "RiskLUT":
        """Build from ``(held, scene, rating 1…5, reason)`` rows; names matched ignoring case.

        P(safe) = (rating − 1) / 4. Pairs not given stay at 0.5 (reason ``MISSING_PAIR``). With
        ``symmetric`` each row also sets (scene, held) unless that pair is given itself.
        A later row for the same ordered pair replaces an earlier one. Reasons not yet
        in ``reasons`` are appended to the vocabulary.
        """
        names = tuple(str(n) for n in names)
        q = len(names)
        p_safe = np.full((q, q), NEUTRAL, np.float32)
        reason = np.full((q, q), MISSING_PAIR, np.int32)
        vocab = list(reasons)
        given = {}
        for row, (a, b, rating, why) in enumerate(ratings):
            rating = float(rating)
            if not 1.0 <= rating <= 5.0:
                raise ValueError(f"rating row {row} ({a!r}, {b!r}): rating {rating} outside 1…5")
            i, j = category_index(names, a), category_index(names, b)
            rid = NO_REASON
            if why:
                if why not in vocab:
                    vocab.append(why)
                rid = vocab.index(why)
            given[(i, j)] = ((rating - 1.0) / 4.0, rid)
        for (i, j), (p, rid) in given.items():
            p_safe[i, j], reason[i, j] = p, rid
            if symmetric and (j, i) not in given:
                p_safe[j, i], reason[j, i] = p, rid
        return cls(jnp.asarray(p_safe), jnp.asarray(reason), names, tuple(vocab))

    def pair(self, held: str, scene: str) -> tuple[float, str | None]:
        """(P(safe), reason) of one named pair."""
        i, j = category_index(self.names, held), category_index(self.names, scene)
        rid = int(self.reason[i, j])
        return float(self.p_safe[i, j]), (self.reasons[rid] if rid >= 0 else None)

    def colours(self) -> tuple[tuple[int, int, int], ...]:
        """RGB per reason: the LUT's own palette, else evenly spaced hues."""
        if len(self.palette) == len(self.reasons):
            return self.palette
        import colorsys

        n = max(len(self.reasons), 1)
        return tuple(
            tuple(int(255 * c) for c in colorsys.hsv_to_rgb(i / n, 0.65, 1.0))
            for i in range(len(self.reasons))
        )


@dataclass(frozen=True)
class PriorConfig:
    """How a feature is assigned a category and a P(safe) (static: it shapes the program).

    Attributes:
        mode: ``top1`` (the paper: the nearest centroid's category and its P(safe));
            ``expected`` (the original code's default: P(safe) = Σₖ wₖ h(categoryₖ) over the
            ``top_k`` nearest centroids, wₖ = softmax(temperature · cosₖ); category images
            show the nearest centroid's category); ``vote`` (the category with the largest
            summed weight over the ``top_k``, and its P(safe)).
        top_k: centroids in ``expected`` and ``vote``.
        temperature: softmax temperature of the cosine weights.
        tau: open-set threshold: best cosine below it → unknown (h = 0.5, category −1).
    """

    mode: PriorMode = "top1"
    top_k: int = 5
    temperature: float = 20.0
    tau: float = 0.65

    def __post_init__(self):
        check_mode("PriorConfig.mode", self.mode, PriorMode)
        if not isinstance(self.top_k, int) or self.top_k < 1:
            raise ValueError(f"PriorConfig.top_k must be an int ≥ 1, got {self.top_k!r}")
        for name, ok, want in (
            ("temperature", lambda v: 0 < v < math.inf, "a finite number > 0"),
            ("tau", lambda v: -1 <= v <= 1, "a cosine in [-1, 1]"),
        ):
            value = getattr(self, name)
            if not isinstance(value, numbers.Real) or isinstance(value, bool) or not ok(value):
                raise ValueError(f"PriorConfig.{name} must be {want}, got {value!r}")


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Classes:
    """Categories of a set of features ``[...]`` (:func:`classify`); −1 is unknown.

    Attributes:
        category: ``[...]`` the category shown in category images: the nearest centroid's
            (``top1``, ``expected``) or the vote's winner (``vote``).
        nearest: ``[...]`` the nearest centroid's category (it names the hazard reason).
        candidates: ``[..., k]`` categories the prior averages over (k = 1 but for
            ``expected``).
        weights: ``[..., k]`` their weights (summing to 1).
    """

    category: jax.Array
    nearest: jax.Array
    candidates: jax.Array
    weights: jax.Array


def classify(
    features: jax.Array,
    lut: ObjectLUT,
    cfg: PriorConfig = PriorConfig(),
    cos: jax.Array | None = None,
) -> Classes:
    """Categories of unit ``features[..., c]`` by cosine similarity to the LUT's centroids.

    ``cos`` passes ``features @ lut.centroids.T`` when the caller has it already.
    """
    cos = features @ lut.centroids.T if cos is None else cos  # [..., q*k]
    best = jnp.argmax(cos, axis=-1)
    known = jnp.take_along_axis(cos, best[..., None], axis=-1)[..., 0] >= cfg.tau
    nearest = jnp.where(known, lut.category[best], UNKNOWN)
    if cfg.mode == "top1":
        return Classes(nearest, nearest, nearest[..., None], jnp.ones_like(cos[..., :1]))
    k = min(cfg.top_k, cos.shape[-1])
    top_cos, top_idx = jax.lax.top_k(cos, k)
    weights = jax.nn.softmax(cfg.temperature * top_cos, axis=-1)
    cats = lut.category[top_idx]  # [..., k]
    if cfg.mode == "expected":
        return Classes(nearest, nearest, jnp.where(known[..., None], cats, UNKNOWN), weights)
    # vote: a candidate's vote is the weight of all candidates sharing its category
    same = cats[..., :, None] == cats[..., None, :]
    votes = jnp.sum(jnp.where(same, weights[..., None, :], 0.0), axis=-1)
    winner = jnp.take_along_axis(cats, jnp.argmax(votes, axis=-1)[..., None], axis=-1)[..., 0]
    winner = jnp.where(known, winner, UNKNOWN)
    return Classes(winner, nearest, winner[..., None], jnp.ones_like(cos[..., :1]))


def prior(held: jax.Array, classes: Classes, lut: RiskLUT) -> tuple[jax.Array, jax.Array]:
    """h = Σₖ wₖ P(safe | held, candidateₖ) and the reason id of (held, nearest).

    Unknown held objects or cells get h = 0.5 and reason ``UNKNOWN_OBJECT``; a pair missing
    from the risk LUT counts 0.5 (the LUT's default, reason ``MISSING_PAIR``).

    Args:
        held: ``[]`` int held-object category (−1, or any id outside ``[0, q)``: unknown;
            the concrete-input wrappers refuse out-of-range ids).
        classes: :func:`classify` of the scene cells ``[...]``.
        lut: the risk LUT.

    Returns:
        ``(h[...], reason[...])``.
    """
    known = (held >= 0) & (held < lut.p_safe.shape[0])  # out of range: unknown, not clamped
    row = jnp.where(known, held, 0)
    p = lut.p_safe[row, jnp.maximum(classes.candidates, 0)]  # [..., k]
    h = jnp.sum(classes.weights * p, axis=-1)
    h = jnp.where(known & (classes.category >= 0), h, NEUTRAL)
    ok = known & (classes.nearest >= 0)
    reason = jnp.where(ok, lut.reason[row, jnp.maximum(classes.nearest, 0)], UNKNOWN_OBJECT)
    return h, reason

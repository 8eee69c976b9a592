"""The prior h(φ) = P(safe | φ): object LUT (what is there) and risk LUT (how bad is it).

The object LUT maps a unit feature to a category by cosine similarity to ``q·k`` unit
centroids (top-1, or a soft vote of the top-5 weighted by softmax(temperature · cos));
below the open-set threshold τ the cell is *unknown* (category −1, h = 0.5). The risk LUT
holds P(safe) = (rating − 1) / 4 for every (held category, scene category) and a hazard
reason id per pair; a missing pair is 0.5 with reason −1.
"""

import difflib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

UNKNOWN = -1  # category / reason id of an unknown cell or a pair without a reason
NEUTRAL = 0.5  # P(safe) of unknown cells and missing pairs


def _unit(x: np.ndarray, axis: int = -1) -> np.ndarray:
    return x / np.maximum(np.linalg.norm(x, axis=axis, keepdims=True), 1e-12)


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
        return cls(jnp.asarray(_unit(centroids)), jnp.asarray(category, jnp.int32), names)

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
        return _unit(cents.mean(axis=0))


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
        reason: ``[q, q]`` int32 index into ``reasons``, −1 for none (a leaf).
        names: the q category names (static; the object LUT's order).
        reasons: hazard-reason vocabulary (static).
    """

    p_safe: jax.Array
    reason: jax.Array
    names: tuple[str, ...] = field(metadata=dict(static=True))
    reasons: tuple[str, ...] = field(metadata=dict(static=True))

    @classmethod
    def from_ratings(
        cls,
        names: Sequence[str],
        ratings: Iterable[tuple[str, str, float, str | None]],
        reasons: Sequence[str] = (),
        symmetric: bool = True,
    ) -> "RiskLUT":
        """Build from ``(held, scene, rating 1…5, reason)`` rows; names matched ignoring case.

        P(safe) = (rating − 1) / 4. Pairs not given stay at 0.5 with no reason. With
        ``symmetric`` each row also sets (scene, held) unless that pair is given itself.
        A later row for the same ordered pair replaces an earlier one. Reasons not yet
        in ``reasons`` are appended to the vocabulary.
        """
        names = tuple(str(n) for n in names)
        q = len(names)
        p_safe = np.full((q, q), NEUTRAL, np.float32)
        reason = np.full((q, q), UNKNOWN, np.int32)
        vocab = list(reasons)
        given = {}
        for row, (a, b, rating, why) in enumerate(ratings):
            rating = float(rating)
            if not 1.0 <= rating <= 5.0:
                raise ValueError(f"rating row {row} ({a!r}, {b!r}): rating {rating} outside 1…5")
            i, j = category_index(names, a), category_index(names, b)
            rid = UNKNOWN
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


@dataclass(frozen=True)
class PriorConfig:
    """How a feature is assigned a category (static: it shapes the program).

    Attributes:
        mode: ``top1`` (nearest centroid) or ``soft`` (vote of the ``top_k`` nearest).
        top_k: centroids in the soft vote.
        temperature: softmax temperature of the soft vote's cosine weights.
        tau: open-set threshold: best cosine below it → unknown.
    """

    mode: str = "top1"
    top_k: int = 5
    temperature: float = 20.0
    tau: float = 0.65

    def __post_init__(self):
        if self.mode not in ("top1", "soft"):
            raise ValueError(f"PriorConfig.mode must be 'top1' or 'soft', got {self.mode!r}")
        if self.top_k < 1:
            raise ValueError(f"PriorConfig.top_k must be ≥ 1, got {self.top_k}")


def classify(
    features: jax.Array, lut: ObjectLUT, cfg: PriorConfig = PriorConfig()
) -> tuple[jax.Array, jax.Array]:
    """Category of unit ``features[..., c]``.

    Returns:
        ``(category[...], nearest[...])``: the voted category (−1 when unknown) and the
        top-1 centroid's category (−1 when unknown), which names the hazard reason.
    """
    cos = features @ lut.centroids.T  # [..., q*k]
    best = jnp.argmax(cos, axis=-1)
    known = jnp.take_along_axis(cos, best[..., None], axis=-1)[..., 0] >= cfg.tau
    nearest = lut.category[best]
    if cfg.mode == "soft":
        k = min(cfg.top_k, cos.shape[-1])
        top_cos, top_idx = jax.lax.top_k(cos, k)
        weights = jax.nn.softmax(cfg.temperature * top_cos, axis=-1)
        cats = lut.category[top_idx]  # [..., k]
        # A candidate's vote is the weight of all candidates sharing its category.
        same = cats[..., :, None] == cats[..., None, :]
        votes = jnp.sum(jnp.where(same, weights[..., None, :], 0.0), axis=-1)
        category = jnp.take_along_axis(cats, jnp.argmax(votes, axis=-1)[..., None], axis=-1)[..., 0]
    else:
        category = nearest
    return jnp.where(known, category, UNKNOWN), jnp.where(known, nearest, UNKNOWN)


def prior(
    held: jax.Array, category: jax.Array, nearest: jax.Array, lut: RiskLUT
) -> tuple[jax.Array, jax.Array]:
    """h = P(safe | held, scene) and the reason id, 0.5 / −1 where either is unknown.

    Args:
        held: ``[]`` int held-object category (−1 unknown).
        category: ``[...]`` scene categories from :func:`classify`.
        nearest: ``[...]`` top-1 scene categories (for the reason).
        lut: the risk LUT.
    """
    ok = (held >= 0) & (category >= 0)
    h = jnp.where(ok, lut.p_safe[jnp.maximum(held, 0), jnp.maximum(category, 0)], NEUTRAL)
    ok_r = (held >= 0) & (nearest >= 0)
    reason = jnp.where(ok_r, lut.reason[jnp.maximum(held, 0), jnp.maximum(nearest, 0)], UNKNOWN)
    return h, reason

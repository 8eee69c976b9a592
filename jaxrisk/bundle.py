"""A model bundle: likelihood network + object LUT + risk LUT, everything scoring needs."""

from collections.abc import Sequence
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np
from flax import nnx

from jaxrisk.likelihood import RiskField, RiskFieldConfig
from jaxrisk.prior import ObjectLUT, RiskLUT


@dataclass
class ModelBundle:
    """The three learned/declared parts of the method, consistent with each other.

    Attributes:
        model: the likelihood :class:`RiskField`; its config carries D.
        object_lut: feature → category (centroids over ``c`` features).
        risk_lut: (held, scene) category → P(safe) and reason, same category list.
    """

    model: RiskField
    object_lut: ObjectLUT
    risk_lut: RiskLUT

    def __post_init__(self):
        if self.object_lut.names != self.risk_lut.names:
            raise ValueError(
                "object_lut and risk_lut must list the same categories in the same order"
            )
        c = self.model.cfg.features
        if self.object_lut.features != c:
            raise ValueError(
                f"object_lut centroids have c = {self.object_lut.features}, the model {c}"
            )

    @property
    def config(self) -> RiskFieldConfig:
        return self.model.cfg

    @property
    def categories(self) -> tuple[str, ...]:
        return self.object_lut.names


def random_bundle(
    cfg: RiskFieldConfig,
    categories: Sequence[str],
    *,
    centroids_per_category: int = 2,
    seed: int = 0,
) -> ModelBundle:
    """A bundle with random weights, random centroids and a random symmetric risk LUT.

    For tests, benchmarks and smoke runs: the numbers it produces mean nothing.
    """
    rng = np.random.default_rng(seed)
    q, k = len(categories), centroids_per_category
    model = RiskField(cfg, rngs=nnx.Rngs(seed))
    centroids = rng.normal(size=(q * k, cfg.features)).astype(np.float32)
    lut = ObjectLUT.create(centroids, np.repeat(np.arange(q), k), categories)
    ratings = rng.integers(1, 6, size=(q, q)).astype(np.float32)
    ratings = np.triu(ratings) + np.triu(ratings, 1).T
    reasons = ("spillage", "crushing", "electrocution")
    reason = rng.integers(-1, len(reasons), size=(q, q)).astype(np.int32)
    reason = np.triu(reason) + np.triu(reason, 1).T
    risk = RiskLUT(jnp.asarray((ratings - 1) / 4), jnp.asarray(reason), lut.names, reasons)
    return ModelBundle(model, lut, risk)

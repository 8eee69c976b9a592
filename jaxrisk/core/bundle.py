"""A model bundle: likelihood network + object LUT + risk LUT, everything scoring reads.

The bundle is one pytree — the network's parameters and the LUT arrays are its leaves;
the network's graph, the category names and the reasons are static — so it goes into
``jax.jit``/``vmap``/``grad`` as an argument of :func:`jaxrisk.score`.
"""

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx
from flax.core import FrozenDict

from jaxrisk.core.likelihood import RiskField, RiskFieldConfig
from jaxrisk.core.nn import Network
from jaxrisk.core.prior import ObjectLUT, RiskLUT


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class ModelBundle:
    """The three learned/declared parts of the method, consistent with each other.

    Build one with :meth:`create` (which checks consistency) or load one with
    :func:`jaxrisk.load_bundle`.

    Attributes:
        likelihood: the :class:`RiskField`, split (parameters are leaves); its config
            carries D.
        object_lut: feature → category (centroids over ``c`` features).
        risk_lut: (held, scene) category → P(safe) and reason, same category list.
        training: how the likelihood was trained (config and data summary), when known.
        members: an ensemble of likelihood networks of the same layout, their parameters
            stacked on a leading member axis (``ScoreConfig.risk`` ``mean``/``upper``);
            None: one network (the paper).
    """

    likelihood: Network
    object_lut: ObjectLUT
    risk_lut: RiskLUT
    training: FrozenDict | None = field(default=None, metadata=dict(static=True))
    members: Network | None = None

    @classmethod
    def create(
        cls,
        model: RiskField,
        object_lut: ObjectLUT,
        risk_lut: RiskLUT,
        training: Mapping | None = None,
        members: Sequence[RiskField] | None = None,
    ) -> "ModelBundle":
        """Check that the parts fit together and split the network(s) once.

        ``members``: an ensemble (≥ 2 networks of ``model``'s config) stored beside
        ``model``, the network ``risk="single"`` scores with.

        Raises:
            ValueError: the LUTs list different categories, the centroids' width is not
                the network's, or the members' config is not ``model``'s.
        """
        if object_lut.names != risk_lut.names:
            raise ValueError(
                "object_lut and risk_lut must list the same categories in the same order"
            )
        c = model.cfg.features
        if object_lut.features != c:
            raise ValueError(f"object_lut centroids have c = {object_lut.features}, the model {c}")
        frozen = None if training is None else FrozenDict(_hashable(dict(training)))
        stack = None
        if members is not None:
            members = list(members)
            if len(members) < 2 or any(m.cfg != model.cfg for m in members):
                raise ValueError(
                    "members must be ≥ 2 networks of the bundle network's config, got "
                    f"{len(members)} ({sorted({str(m.cfg) for m in members})[:2]})"
                )
            parts = [nnx.split(m, nnx.Param) for m in members]
            params = jax.tree.map(lambda *x: jnp.stack(x), *(p for _, p in parts))
            stack = Network(params, parts[0][0])
        return cls(Network.of(model), object_lut, risk_lut, frozen, stack)

    def with_risk_lut(self, risk_lut: RiskLUT) -> "ModelBundle":
        """This bundle with another risk LUT over the same categories (an edited prior);
        the network is shared as it is, so compiled programs are reused."""
        if risk_lut.names != self.risk_lut.names:
            raise ValueError("risk_lut must list the bundle's categories in the same order")
        return replace(self, risk_lut=risk_lut)

    def program_key(self) -> "ModelBundle":
        """This bundle without the labels no computation reads (reason names and colours,
        the training record): what a compiled program is keyed on, so a new reason or a
        new record does not retrace."""
        lut = replace(self.risk_lut, reasons=(), palette=())
        return replace(self, risk_lut=lut, training=None)

    @cached_property
    def model(self) -> RiskField:
        """The likelihood network (merged from :attr:`likelihood`)."""
        return self.likelihood.module()

    @property
    def ensemble_size(self) -> int:
        """Networks in the ensemble (1: no ensemble)."""
        return 1 if self.members is None else int(jax.tree.leaves(self.members.params)[0].shape[0])

    @property
    def config(self) -> RiskFieldConfig:
        return self.model.cfg

    @property
    def categories(self) -> tuple[str, ...]:
        return self.object_lut.names


def _hashable(value):
    if isinstance(value, Mapping):
        return FrozenDict({str(k): _hashable(v) for k, v in value.items()})
    if isinstance(value, list | tuple):
        return tuple(_hashable(v) for v in value)
    return value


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
    return ModelBundle.create(model, lut, risk)

"""``Scorer``: validate a call's inputs on the host, then run one jitted :func:`score`."""

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxrisk.core import checks
from jaxrisk.core.bundle import ModelBundle
from jaxrisk.core.config import ScoreConfig
from jaxrisk.core.inputs import FrameBatch, HeldObjects, check_held
from jaxrisk.core.results import ScoreResult
from jaxrisk.core.score import score
from jaxrisk.core.search import SearchIndex, search_index
from jaxrisk.core.stages import likelihood_weights, network_constants

_SCORE = jax.jit(score, static_argnames=("config",))


class Scorer:
    """Scores feature batches with one compiled program per input shape.

    A thin wrapper of :func:`jaxrisk.score`: it checks every input with a clear error
    (shapes and dtypes always; values such as finite intrinsics when they are concrete)
    and calls ``jax.jit(score)`` with its bundle and config. It works inside your own
    ``jax.jit``, ``jax.vmap`` and ``jax.grad`` as well; a second call with equal shapes
    does not retrace.

    Example::

        scorer = Scorer(bundle, ScoreConfig(distance="depth"))
        held = held_objects(bundle, names=["solo cup"])
        result = scorer(features, depth, held)        # features [b,t,h,w,c], depth [b,t,H,W]
        result.trajectory_values, result.ranking      # [b, m], [b, m]
    """

    def __init__(self, bundle: ModelBundle, config: ScoreConfig = ScoreConfig(), mesh=None):
        """``mesh``: a :func:`~jaxrisk.core.sharding.rollout_mesh` to split the rollout axis
        over its devices (:mod:`jaxrisk.core.sharding`); None: one device."""
        if not isinstance(bundle, ModelBundle):
            raise TypeError(f"bundle must be a jaxrisk.ModelBundle, got {type(bundle).__name__}")
        if mesh is not None and not isinstance(mesh, jax.sharding.Mesh):
            raise TypeError(f"mesh must be a jax.sharding.Mesh, got {type(mesh).__name__}")
        if config.risk != "single" and bundle.members is None:
            raise ValueError(
                f"ScoreConfig.risk={config.risk!r} needs an ensemble bundle (jaxrisk train "
                "--ensemble K); this bundle has one network: use risk='single'"
            )
        self.bundle = bundle
        self.config = config
        self.mesh = mesh
        self._score = functools.partial(_SCORE, config=config)  # programs shared by Scorers
        self._curves: dict[bytes, jax.Array] = {}  # centroid curves per held objects
        self._index: SearchIndex | None = None  # the shortlist's directions, once

    def batch(
        self,
        features,
        depth,
        held: HeldObjects,
        *,
        intrinsics=None,
        held_position=None,
        valid=None,
    ) -> FrameBatch:
        """Check a call's inputs and wrap them as the :class:`FrameBatch` ``score`` takes.

        Held objects lose their names here (labels are not part of the program, so new
        names with equal shapes do not retrace).
        """
        check_held(held)
        if isinstance(intrinsics, list | tuple):  # (fx, fy, cx, cy) as numbers
            intrinsics = jnp.stack([jnp.asarray(x, jnp.float32) for x in intrinsics], -1)
        checks.held(held.features, held.category, self.bundle.config.features)
        checks.finite("held.features", held.features)
        checks.category_ids("held.category", held.category, len(self.bundle.categories))
        if self.config.distance == "euclidean":
            checks.intrinsics_values(intrinsics)
        return FrameBatch(
            features,
            depth,
            HeldObjects(held.features, held.category),
            intrinsics,
            held_position,
            valid,
        )

    def __call__(
        self,
        features,
        depth,
        held: HeldObjects,
        *,
        intrinsics=None,
        held_position=None,
        valid=None,
    ) -> ScoreResult:
        """Score a batch.

        Args:
            features: ``[b, t, h, w, c]`` float feature grids (normalised here).
            depth: ``[b, t, H, W]`` float depth in metres; ≤ 0, NaN or inf is invalid.
            held: :class:`HeldObjects` (:func:`jaxrisk.held_objects`).
            intrinsics: (fx, fy, cx, cy) of the ``H × W`` depth image, ``[4]``, ``[b, 4]`` or
                ``[b, t, 4]`` (``euclidean`` mode only).
            held_position: ``[b, t, m, 3]`` held-object positions in the camera frame,
                metres (``euclidean`` only); non-finite rows make that frame invalid.
            valid: optional ``[b, t, H, W]`` bool mask of usable pixels.

        Returns:
            A :class:`ScoreResult`.
        """
        batch = self.batch(
            features,
            depth,
            held,
            intrinsics=intrinsics,
            held_position=held_position,
            valid=valid,
        )
        if self.mesh is not None:
            from jaxrisk.core.sharding import sharded_score

            return sharded_score(self.bundle.program_key(), batch, self.config, self.mesh)
        key = self.bundle.program_key()
        curves = self._centroid_curves(key, batch.held)
        return self._score(key, batch, curves=curves, index=self._search_index())

    def _search_index(self) -> SearchIndex | None:
        """With ``search="shortlist"``, the bundle's :func:`search_index`, computed once."""
        if self.config.search != "shortlist":
            return None
        if self._index is None:
            self._index = _index_program(self.bundle.object_lut, self.config.search_dims)
        return self._index

    def _centroid_curves(self, bundle: ModelBundle, held: HeldObjects) -> jax.Array | None:
        """With ``likelihood="centroids"``, the curves of ``held``, computed once per held
        objects (the network per (held object, centroid) pair: most of a small call's
        time) and kept for the next calls; None otherwise or inside a user's trace."""
        if self.config.likelihood != "centroids":
            return None
        if not (checks.concrete(held.features) and checks.concrete(held.category)):
            return None
        features, category = np.asarray(held.features), np.asarray(held.category)
        tag = repr((features.shape, features.dtype)).encode() + features.tobytes()
        tag += category.tobytes()
        if tag not in self._curves:
            if len(self._curves) >= 16:
                self._curves.clear()
            self._curves[tag] = _curves_program(bundle, held, self.config)
        return self._curves[tag]


@functools.partial(jax.jit, static_argnames=("config",))
def _curves_program(bundle: ModelBundle, held: HeldObjects, config: ScoreConfig) -> jax.Array:
    return network_constants(bundle, held, config, likelihood_weights(bundle, config))


_index_program = jax.jit(search_index, static_argnames=("dims",))

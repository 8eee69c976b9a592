"""What scoring takes: the held objects and a batch of frames (pytrees)."""

from collections.abc import Sequence
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from jaxrisk.core import checks
from jaxrisk.core.bundle import ModelBundle
from jaxrisk.core.geometry import unit
from jaxrisk.core.prior import UNKNOWN, PriorConfig, category_index, classify


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class HeldObjects:
    """The ``m`` manipulated objects.

    Attributes:
        features: ``[m, c]`` unit features.
        category: ``[m]`` int32 category ids (−1 unknown: h = 0.5 everywhere).
        names: labels for outputs (static; empty inside the scorer's program).
    """

    features: jax.Array
    category: jax.Array
    names: tuple[str, ...] = field(default=(), metadata=dict(static=True))

    @property
    def m(self) -> int:
        return int(self.features.shape[0])


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class FrameBatch:
    """``b`` rollouts × ``t`` frames to score against ``m`` held objects.

    Attributes:
        features: ``[b, t, h, w, c]`` feature grids (normalised inside), or raw frames
            ``[b, t, ...]`` that :func:`jaxrisk.score`'s ``featurize`` turns into grids.
        depth: ``[b, t, H, W]`` metres; ≤ 0, NaN or inf is an invalid pixel.
        held: the held objects.
        intrinsics: (fx, fy, cx, cy) of the ``H × W`` depth image: ``[4]``, ``[b, 4]`` or
            ``[b, t, 4]`` (``euclidean`` distance only).
        held_position: ``[b, t, m, 3]`` held-object positions in the camera frame, metres
            (``euclidean`` only); a non-finite row makes that frame invalid.
        valid: optional ``[b, t, H, W]`` bool mask of usable pixels.
    """

    features: jax.Array
    depth: jax.Array
    held: HeldObjects
    intrinsics: jax.Array | None = None
    held_position: jax.Array | None = None
    valid: jax.Array | None = None


def check_held(held, name: str = "held") -> None:
    """A TypeError naming ``name`` unless ``held`` is :class:`HeldObjects`."""
    if not isinstance(held, HeldObjects):
        raise TypeError(
            f"{name} must be jaxrisk.HeldObjects — made by jaxrisk.held_objects(bundle, "
            f"names=[...]) or held_objects(bundle, features=[m, c]) — got {type(held).__name__}"
            + (f" {held!r}" if isinstance(held, str | list | tuple) else "")
        )


def held_objects(
    bundle: ModelBundle,
    names: Sequence[str] | str | None = None,
    features=None,
    prior: PriorConfig = PriorConfig(),
) -> HeldObjects:
    """Held objects by category name, by feature ``[m, c]``, or both (a name sets the category).

    A name alone uses the unit mean of that category's LUT centroids as its feature; a
    feature alone is classified with the object LUT (unknown → category −1). Unknown names
    raise a ValueError listing close matches. Features may be traced (inside a user's
    transformation); their labels are then ``held 0``, ``held 1``, …

    Raises:
        ValueError: no names or features, unknown names, mismatched counts or widths,
            non-finite features.
    """
    lut = bundle.object_lut
    if names is None and features is None:
        raise ValueError("held objects need names, features, or both")
    if isinstance(names, str):
        names = [names]
    cats = None
    if names is not None:
        cats = np.array([category_index(lut.names, n) for n in names], np.int32)
        if features is None:
            features = (
                np.stack([lut.category_feature(c) for c in cats])
                if len(cats)
                else np.zeros((0, lut.features), np.float32)
            )
    checks.held(features, None, lut.features)
    checks.finite("held.features", features)
    feats = unit(jnp.asarray(features, jnp.float32))
    if cats is not None:
        if len(cats) != len(feats):
            raise ValueError(f"got {len(cats)} held names but {len(feats)} held features")
        return HeldObjects(feats, jnp.asarray(cats), tuple(names))
    category = classify(feats, lut, prior).category.astype(jnp.int32)
    if checks.concrete(category):
        labels = tuple(lut.names[c] if c != UNKNOWN else "unknown" for c in np.asarray(category))
    else:
        labels = tuple(f"held {i}" for i in range(len(feats)))
    return HeldObjects(feats, category, labels)

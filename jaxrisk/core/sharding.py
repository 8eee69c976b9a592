"""The rollout axis over a device mesh: one scoring program spread over every local device.

JAX is the distributed engine: inputs are placed once with a ``NamedSharding`` that splits
the rollout axis ``b`` over the mesh axis ``"rollouts"`` (the bundle replicated), and the
same jitted :func:`~jaxrisk.core.score.score` runs on all devices (XLA partitions it; every
rollout is scored independently, so nothing but the ranking crosses devices). A ``b`` that
does not divide by the device count is padded with copies of the last rollout whose every
pixel is invalid; the padding is cut off before the ranking is taken, so the result equals
the single-device run: same values (to float tolerance), identical ranking.

Example::

    mesh = rollout_mesh()                                  # every local device
    scorer = Scorer(bundle, ScoreConfig(), mesh=mesh)      # or sharded_score(bundle, batch, ...)
    result = scorer(features, depth, held)                 # b split over the devices
"""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from jaxrisk.core.config import ScoreConfig
from jaxrisk.core.inputs import FrameBatch
from jaxrisk.core.results import ScoreResult
from jaxrisk.core.score import score
from jaxrisk.core.values import ranking

ROLLOUTS = "rollouts"


def rollout_mesh(devices=None) -> Mesh:
    """A 1-D mesh named ``"rollouts"`` over ``devices`` (default: every local device)."""
    devices = list(jax.local_devices() if devices is None else devices)
    if not devices:
        raise ValueError("rollout_mesh needs at least one device")
    return Mesh(np.asarray(devices), (ROLLOUTS,))


def pad_rows(x, extra: int, fill=None):
    """``x`` with ``extra`` rows appended along axis 0: copies of its last row, or ``fill``."""
    if x is None or extra == 0:
        return x
    x = jnp.asarray(x)
    if fill is None:
        tail = jnp.repeat(x[-1:], extra, axis=0)
    else:
        tail = jnp.full((extra, *x.shape[1:]), fill, x.dtype)
    return jnp.concatenate([x, tail], axis=0)


def pad_rollouts(batch: FrameBatch, multiple: int) -> tuple[FrameBatch, int]:
    """``(batch padded to a multiple of rollouts, b)``; padded rollouts see no valid pixel."""
    b = int(batch.features.shape[0])
    extra = -b % multiple
    if extra == 0:
        return batch, b
    depth = jnp.asarray(batch.depth)
    valid = batch.valid if batch.valid is not None else jnp.ones(depth.shape, bool)
    k = batch.intrinsics
    per_rollout_k = k is not None and jnp.ndim(k) >= 2
    padded = dataclasses.replace(
        batch,
        features=pad_rows(batch.features, extra),
        depth=pad_rows(depth, extra),
        valid=pad_rows(jnp.asarray(valid, bool), extra, fill=False),
        held_position=pad_rows(batch.held_position, extra),
        intrinsics=pad_rows(k, extra) if per_rollout_k else k,
    )
    return padded, b


def _rollout_specs(batch: FrameBatch) -> FrameBatch:
    """The partition of every leaf of ``batch``: per-rollout arrays split, the rest whole."""
    k = batch.intrinsics
    split = lambda x: None if x is None else P(ROLLOUTS)  # noqa: E731
    return FrameBatch(
        features=P(ROLLOUTS),
        depth=P(ROLLOUTS),
        held=jax.tree_util.tree_map(lambda _: P(), batch.held),
        intrinsics=None if k is None else (P(ROLLOUTS) if jnp.ndim(k) >= 2 else P()),
        held_position=split(batch.held_position),
        valid=split(batch.valid),
    )


def place(batch: FrameBatch, mesh: Mesh) -> FrameBatch:
    """Put every array of ``batch`` on ``mesh``: per-rollout ones split along the rollouts."""
    return jax.tree_util.tree_map(
        lambda spec, x: None if spec is None else jax.device_put(x, NamedSharding(mesh, spec)),
        _rollout_specs(batch),
        batch,
        is_leaf=lambda x: x is None or isinstance(x, P),
    )


def cut(result: ScoreResult, b: int) -> ScoreResult:
    """The first ``b`` rollouts of a padded result, ranked among themselves."""
    keep = lambda x: None if x is None else x[:b]  # noqa: E731
    traj = result.trajectory_values[:b]
    return ScoreResult(
        frame_values=keep(result.frame_values),
        frame_valid=keep(result.frame_valid),
        trajectory_values=traj,
        trajectory_valid=keep(result.trajectory_valid),
        ranking=ranking(traj),
        images=jax.tree_util.tree_map(keep, result.images),
        frame_corrupt=keep(result.frame_corrupt),
    )


def sharded_score(
    bundle, batch: FrameBatch, config: ScoreConfig, mesh: Mesh, gather: bool = False
) -> ScoreResult:
    """:func:`~jaxrisk.core.score.score` with the rollouts of ``batch`` split over ``mesh``:
    every device scores its rollouts (``jax.shard_map``), then the padding is cut and the
    ranking taken over all rollouts. A host-level call (it places data on devices).

    Args:
        gather: return arrays on one device (host-readable at once) rather than sharded.

    Raises:
        ValueError: called on traced inputs (inside a ``jit``/``vmap``/``grad``).
    """
    if isinstance(batch.features, jax.core.Tracer):
        raise ValueError(
            "a sharded score places its inputs on the mesh's devices: call it outside "
            "jit/vmap/grad (inside them, use a Scorer without a mesh, or jaxrisk.score)"
        )
    padded, b = pad_rollouts(batch, mesh.size)
    specs = _rollout_specs(padded)
    key = (config, mesh, str(specs))
    if key not in _SHARDED:  # one program per config, mesh and input layout, for all scorers
        local = jax.shard_map(
            functools.partial(score, config=config),
            mesh=mesh,
            in_specs=(P(), specs),
            out_specs=P(ROLLOUTS),  # every output has the rollouts first; ranking redone
            check_vma=False,
        )
        _SHARDED[key] = jax.jit(local)
    bundle = jax.device_put(bundle, NamedSharding(mesh, P()))
    result = cut(_SHARDED[key](bundle, place(padded, mesh)), b)
    if gather:
        result = jax.device_put(result, jax.local_devices()[0])
    return result


_SHARDED: dict = {}

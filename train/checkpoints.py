"""Training checkpoints: ``best/`` and ``last/`` under a directory, each written atomically.

A checkpoint holds ``state/`` (orbax: ``step``, ``params`` as a plain nested dict and
``opt_state``) and ``meta.json`` (model and training configs, epoch, history).
:func:`load_model` restores the network from ``params`` alone, without building an
optimizer; :func:`restore_state` restores a whole :class:`~.fit.TrainState` into the
structure of a fresh one (to resume).
"""

import os

import jax
import jax.numpy as jnp
from flax import nnx

from jaxrisk.core.likelihood import RiskField, RiskFieldConfig
from jaxrisk.io import trees
from jaxrisk.io.atomic import atomic_directory, write_json
from jaxrisk.io.tables import read_json


def exists(directory: str, name: str) -> bool:
    return os.path.isfile(os.path.join(directory, name, "meta.json"))


def save_checkpoint(directory: str, name: str, state, meta: dict) -> None:
    """Write ``state`` (a TrainState) and ``meta`` to ``directory/name``, atomically."""
    tree = dict(step=state.step, params=nnx.to_pure_dict(state.params), opt_state=state.opt_state)
    with atomic_directory(
        os.path.join(directory, name), marker="meta.json", what="checkpoint"
    ) as tmp:
        trees.save(os.path.join(tmp, "state"), tree)
        write_json(os.path.join(tmp, "meta.json"), meta)


def checkpoint_meta(path: str) -> dict:
    try:
        return read_json(os.path.join(path, "meta.json"))
    except (OSError, ValueError) as err:
        raise ValueError(f"{path!r} is not a training checkpoint: {err}") from err


def load_model(path: str) -> RiskField:
    """The RiskField saved in a checkpoint directory (``best/`` or ``last/``)."""
    meta = checkpoint_meta(path)
    cfg = RiskFieldConfig.from_dict(meta["model"])
    model = nnx.eval_shape(lambda: RiskField(cfg, rngs=nnx.Rngs(0)))
    stored = trees.restore(os.path.join(path, "state"))  # as stored: no optimizer needed
    params = jax.tree_util.tree_map(jnp.asarray, trees.int_keys(stored["params"]))
    nnx.update(model, nnx.State(params))
    return model


def restore_state(directory: str, name: str, like):
    """``(state, meta)`` from ``directory/name``, in the structure of the TrainState ``like``."""
    path = os.path.join(directory, name)
    meta = checkpoint_meta(path)
    target = dict(step=like.step, params=nnx.to_pure_dict(like.params), opt_state=like.opt_state)
    stored = trees.restore(os.path.join(path, "state"), target)
    params = jax.tree_util.tree_map(jnp.copy, like.params)
    nnx.replace_by_pure_dict(params, trees.int_keys(stored["params"]))
    state = type(like)(
        jnp.asarray(stored["step"], jnp.int32), params, stored["opt_state"], like.graphdef, like.tx
    )
    return state, meta

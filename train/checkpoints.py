"""Training checkpoints: ``best/`` and ``last/`` under a directory, each written atomically.

A checkpoint holds ``state/`` (orbax: ``step``, ``params`` as a plain nested dict and
``opt_state``; an ensemble's also ``best``, each member's best parameters, all with a
leading member axis) and ``meta.json`` (model and training configs, epoch, history).
:func:`load_model` restores the network from ``params`` alone, without building an
optimizer; :func:`restore_state` restores a whole :class:`~.fit.TrainState` into the
structure of a fresh one (to resume).
"""

import os

import jax
import jax.numpy as jnp
from flax import nnx

from jaxrisk.core.likelihood import RiskField, RiskFieldConfig
from jaxrisk.readers.tables import read_json
from jaxrisk.storage import trees
from jaxrisk.writers.atomic import atomic_directory, write_json


def exists(directory: str, name: str) -> bool:
    return os.path.isfile(os.path.join(directory, name, "meta.json"))


def save_checkpoint(directory: str, name: str, state, meta: dict) -> None:
    """Write ``state`` (a TrainState) and ``meta`` to ``directory/name``, atomically."""
    tree = dict(step=state.step, params=nnx.to_pure_dict(state.params), opt_state=state.opt_state)
    save_tree(directory, name, tree, meta)


def save_tree(directory: str, name: str, tree: dict, meta: dict) -> None:
    """Write the array tree ``tree`` and ``meta`` to ``directory/name``: the folder appears
    whole or not at all (an interrupted write leaves the previous checkpoint)."""
    with atomic_directory(
        os.path.join(directory, name), marker="meta.json", what="checkpoint"
    ) as tmp:
        trees.save(os.path.join(tmp, "state"), tree)
        write_json(os.path.join(tmp, "meta.json"), meta)


def restore_tree(directory: str, name: str, target: dict) -> tuple[dict, dict]:
    """``(tree, meta)`` of ``directory/name``, the arrays in the structure of ``target``."""
    path = os.path.join(directory, name)
    meta = checkpoint_meta(path)
    return trees.restore(os.path.join(path, "state"), target), meta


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


def params_like(like, stored: dict):
    """An ``nnx.State`` shaped like ``like`` holding the pure-dict parameters ``stored``."""
    params = jax.tree_util.tree_map(jnp.copy, like)
    nnx.replace_by_pure_dict(params, trees.int_keys(stored))
    return params


def restore_state(directory: str, name: str, like):
    """``(state, meta)`` from ``directory/name``, in the structure of the TrainState ``like``."""
    target = dict(step=like.step, params=nnx.to_pure_dict(like.params), opt_state=like.opt_state)
    stored, meta = restore_tree(directory, name, target)
    params = params_like(like.params, stored["params"])
    state = type(like)(
        jnp.asarray(stored["step"], jnp.int32), params, stored["opt_state"], like.graphdef, like.tx
    )
    return state, meta

"""An ensemble of likelihood networks trained as one vmapped program, and its spread.

``K`` members share the architecture and the data; each has its own initialisation,
dropout draws and data order (:func:`train_ensemble`). Every optimiser step updates all
of them at once: one ``jax.vmap`` of the training step over the members' parameters,
optimiser states, batches and keys, compiled once. The members' disagreement —
:func:`spread`, the standard deviation of their control values — is the likelihood's own
uncertainty: large where the data did not reach (held-out pairs, a new object), small
where it did.
"""

import dataclasses
import functools
import os

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import nnx

from jaxrisk.core.likelihood import RiskField, RiskFieldConfig
from jaxrisk.train import checkpoints
from jaxrisk.train.dataset import PairSet
from jaxrisk.train.fit import Batch, TrainConfig, optimizer
from jaxrisk.writers.atomic import json_number
from jaxrisk.writers.progress import bar


def _member_loss(params, graphdef, batch: Batch, key) -> jax.Array:
    net = nnx.merge(graphdef, params)
    pred = net.pairs(batch.held, batch.scene, rngs=nnx.Rngs(dropout=key))
    return jnp.mean(jnp.square(pred - batch.target))


def _members_step(graphdef, tx, params, opt_state, step, batches: Batch, keys):
    """One update of every member (leading axis K of params, opt_state, batches, keys)."""

    def one(p, o, batch, key):
        loss, grads = jax.value_and_grad(_member_loss)(
            p, graphdef, batch, jax.random.fold_in(key, step)
        )
        updates, o = tx.update(grads, o, p)
        return optax.apply_updates(p, updates), o, loss

    return jax.vmap(one)(params, opt_state, batches, keys)


_STEP = jax.jit(_members_step, static_argnums=(0, 1), donate_argnums=(2, 3))


@jax.jit
def _members_ctrl(graphdef, params, held, scene):
    """``[K, rows, n]`` control values of every member (no dropout)."""
    return jax.vmap(lambda p: nnx.merge(graphdef, p).pairs(held, scene))(params)


def train_ensemble(
    model_cfg: RiskFieldConfig,
    cfg: TrainConfig,
    members: int,
    train_set: PairSet,
    val_set: PairSet | None = None,
    *,
    checkpoint_dir: str | None = None,
    resume: bool = False,
    stop_after: int | None = None,
    progress: bool = True,
) -> tuple[list[RiskField], list[dict]]:
    """Train ``members`` likelihood networks at once; returns them and the history.

    Member ``k`` is initialised from ``fold_in(key(cfg.seed), k)`` and sees the training
    rows in its own order each epoch; each member keeps its epoch of lowest validation MSE
    (the last epoch without ``val_set``).

    Args:
        checkpoint_dir: where ``last/`` is written after every epoch (the members'
            parameters, optimiser states and best parameters, atomically).
        resume: continue from ``checkpoint_dir/last`` if it exists: the result is the
            uninterrupted run's (same data orders, dropout draws and steps).
        stop_after: stop after this epoch (1-based; simulates an interruption in tests).

    Raises:
        ValueError: ``members`` < 1, an empty training set, or a checkpoint of another
            configuration.
    """
    if not isinstance(members, int) or isinstance(members, bool) or members < 1:
        raise ValueError(f"members must be an integer ≥ 1, got {members!r}")
    if len(train_set) == 0:
        raise ValueError("empty training set")
    root = jax.random.key(cfg.seed)
    keys = [jax.random.split(jax.random.fold_in(root, k)) for k in range(members)]
    nets = [RiskField(model_cfg, rngs=nnx.Rngs(init)) for init, _ in keys]
    graphdef, params = stacked(nets)
    dropout = jnp.stack([d for _, d in keys])
    n = len(train_set)
    per_epoch, size = max(1, n // cfg.batch_size), min(cfg.batch_size, n)
    tx = optimizer(cfg, cfg.epochs * per_epoch)
    opt_state = jax.vmap(tx.init)(params)
    rngs = [np.random.default_rng([cfg.seed, k]) for k in range(members)]
    run = dict(model=model_cfg.to_dict(), train=dataclasses.asdict(cfg), members=members)
    best, best_val, history, step, first = (
        jax.device_get(params),
        np.full(members, np.inf),
        [],
        0,
        1,
    )
    if checkpoint_dir and resume and checkpoints.exists(checkpoint_dir, "last"):
        like = dict(
            step=0,
            params=nnx.to_pure_dict(params),
            opt_state=opt_state,
            best=nnx.to_pure_dict(best),
        )
        meta = checkpoints.checkpoint_meta(os.path.join(checkpoint_dir, "last"))
        if {k: meta.get(k) for k in run} != run:  # before its arrays: they may not fit
            raise ValueError(f"{checkpoint_dir}/last: checkpoint was trained with another config")
        stored, meta = checkpoints.restore_tree(checkpoint_dir, "last", like)
        params = checkpoints.params_like(params, stored["params"])
        best = jax.device_get(checkpoints.params_like(best, stored["best"]))
        opt_state, step = stored["opt_state"], int(stored["step"])
        best_val = np.array([np.inf if v is None else v for v in meta["best_val"]])
        history, first = meta["history"], meta["epoch"] + 1
        for r in rngs:  # the data orders of the epochs done
            for _ in range(meta["epoch"]):
                r.permutation(n)
    epochs = bar(range(first, cfg.epochs + 1), desc="ensemble", enabled=progress)
    for epoch in epochs:
        orders = np.stack([r.permutation(n)[: per_epoch * size] for r in rngs])
        orders = orders.reshape(members, per_epoch, size)
        losses = []
        for s in range(per_epoch):
            rows = orders[:, s]
            batch = Batch(train_set.held[rows], train_set.scene[rows], train_set.target[rows])
            params, opt_state, loss = _STEP(graphdef, tx, params, opt_state, step, batch, dropout)
            losses.append(loss)
            step += 1
        val = member_mse(graphdef, params, val_set)
        history.append(
            dict(
                epoch=epoch,
                train_mse=np.mean(np.stack(jax.device_get(losses)), axis=0).tolist(),
                val_mse=None if val is None else val.tolist(),
            )
        )
        better = np.ones(members, bool) if val is None else val < best_val
        if better.any():
            host = jax.device_get(params)
            best = jax.tree.map(functools.partial(_keep, better), best, host)
            if val is not None:
                best_val = np.where(better, val, best_val)
        if checkpoint_dir:
            tree = dict(
                step=step,
                params=nnx.to_pure_dict(params),
                opt_state=opt_state,
                best=nnx.to_pure_dict(best),
            )
            kept = [json_number(v) for v in best_val]
            meta = dict(run, epoch=epoch, best_val=kept, history=history)
            checkpoints.save_tree(checkpoint_dir, "last", tree, meta)
        if stop_after is not None and epoch >= stop_after:
            break
    return [
        nnx.merge(graphdef, jax.tree.map(functools.partial(_member, k), best))
        for k in range(members)
    ], history


def _keep(better: np.ndarray, old: np.ndarray, new: np.ndarray) -> np.ndarray:
    """``new`` for the members marked ``better`` (leading axis), ``old`` for the rest."""
    return np.where(better.reshape(-1, *([1] * (new.ndim - 1))), new, old)


def _member(k: int, x):
    return x[k]


def member_mse(graphdef, params, pairs: PairSet | None, chunk: int = 4096) -> np.ndarray | None:
    """``[K]`` mean squared control-value error of each member on ``pairs``."""
    if pairs is None or len(pairs) == 0:
        return None
    total = np.zeros(jax.tree.leaves(params)[0].shape[0])
    for i in range(0, len(pairs), chunk):
        ctrl = np.asarray(
            _members_ctrl(graphdef, params, pairs.held[i : i + chunk], pairs.scene[i : i + chunk])
        )
        total += np.sum(np.square(ctrl - pairs.target[i : i + chunk]), axis=(1, 2))
    return total / (len(pairs) * pairs.target.shape[1])


def stacked(models: list[RiskField]):
    """``(graphdef, params with a leading member axis)`` of equally shaped networks."""
    parts = [nnx.split(m, nnx.Param) for m in models]
    return parts[0][0], jax.tree.map(lambda *x: jnp.stack(x), *(p for _, p in parts))


def spread(models: list[RiskField], pairs: PairSet, chunk: int = 4096) -> np.ndarray:
    """``[rows]`` the members' disagreement per row: the standard deviation over members
    of the control values, averaged over the ``n`` controls."""
    graphdef, params = stacked(models)
    out = []
    for i in range(0, len(pairs), chunk):
        ctrl = np.asarray(
            _members_ctrl(graphdef, params, pairs.held[i : i + chunk], pairs.scene[i : i + chunk])
        )
        out.append(ctrl.std(axis=0).mean(axis=-1))
    return np.concatenate(out) if out else np.zeros(0)

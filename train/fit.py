"""Likelihood training with optax; orbax checkpoints ``best/`` and ``last/``; exact resume.

AdamW on a cosine schedule with gradient clipping at a global norm, MSE on control values
(the original recipe). Data order is a permutation drawn from ``(seed, epoch)`` and dropout
keys are ``fold_in(key, step)``, so resuming from ``last/`` after epoch e continues
exactly as an uninterrupted run would.
"""

import dataclasses
import json
import os
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import optax
import orbax.checkpoint as ocp
from flax import nnx
from tqdm import tqdm

from jaxrisk.likelihood import RiskField, RiskFieldConfig
from jaxrisk.outputs import atomic_directory
from train.dataset import PairSet


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings (saved with every checkpoint)."""

    epochs: int = 50
    batch_size: int = 65536
    learning_rate: float = 1e-3
    weight_decay: float = 1e-4
    clip_norm: float = 1.0
    seed: int = 0

    def __post_init__(self):
        if self.epochs < 1 or self.batch_size < 1:
            raise ValueError(f"TrainConfig needs epochs ≥ 1 and batch_size ≥ 1, got {self}")
        if not self.learning_rate > 0:
            raise ValueError(f"TrainConfig.learning_rate must be > 0, got {self.learning_rate}")


def paper() -> TrainConfig:
    """The original: AdamW 1e-3, weight decay 1e-4, cosine over 50 epochs, batch 65,536."""
    return TrainConfig()


def synthetic() -> TrainConfig:
    """For the synthetic world's few thousand pairs (the embedded default)."""
    return TrainConfig(epochs=150, batch_size=256, learning_rate=2e-3, weight_decay=1e-2)


def smoke() -> TrainConfig:
    return TrainConfig(epochs=2, batch_size=16, learning_rate=1e-3)


def _optimizer(cfg: TrainConfig, steps: int) -> optax.GradientTransformation:
    schedule = optax.cosine_decay_schedule(cfg.learning_rate, decay_steps=max(steps, 1))
    return optax.chain(
        optax.clip_by_global_norm(cfg.clip_norm),
        optax.adamw(schedule, weight_decay=cfg.weight_decay),
    )


def _steps_per_epoch(n: int, batch: int) -> int:
    return max(1, n // batch)


def _batches(n: int, batch: int, seed: int, epoch: int):
    order = np.random.default_rng([seed, epoch]).permutation(n)
    size = min(batch, n)
    for i in range(_steps_per_epoch(n, batch)):
        yield order[i * size : (i + 1) * size]


def _save(path: str, tree, meta: dict) -> None:
    """Atomically write a pytree's leaves (orbax) and JSON metadata to ``path``."""
    leaves = {str(i): np.asarray(x) for i, x in enumerate(jax.tree_util.tree_leaves(tree))}
    with atomic_directory(path) as tmp:
        with ocp.StandardCheckpointer() as ckptr:
            ckptr.save(os.path.join(tmp, "state"), leaves)
        with open(os.path.join(tmp, "meta.json"), "w") as f:
            json.dump(meta, f, indent=1)


def _restore(path: str, like):
    with open(os.path.join(path, "meta.json")) as f:
        meta = json.load(f)
    leaves, treedef = jax.tree_util.tree_flatten(like)
    target = {str(i): np.zeros(np.shape(x), np.asarray(x).dtype) for i, x in enumerate(leaves)}
    with ocp.StandardCheckpointer() as ckptr:
        got = ckptr.restore(os.path.join(os.path.abspath(path), "state"), target)
    return jax.tree_util.tree_unflatten(
        treedef, [jnp.asarray(got[str(i)]) for i in range(len(leaves))]
    ), meta


def load_model(path: str) -> RiskField:
    """The RiskField saved in a training checkpoint directory (``best/`` or ``last/``)."""
    with open(os.path.join(path, "meta.json")) as f:
        meta = json.load(f)
    model = RiskField(RiskFieldConfig.from_dict(meta["model"]), rngs=nnx.Rngs(0))
    params = nnx.state(model, nnx.Param)
    tx = _optimizer(TrainConfig(**meta["train"]), 1)
    (params, _), _ = _restore(path, (params, tx.init(params)))
    nnx.update(model, params)
    return model


def train(
    model_cfg: RiskFieldConfig,
    cfg: TrainConfig,
    train_set: PairSet,
    val_set: PairSet | None = None,
    *,
    checkpoint_dir: str | None = None,
    resume: bool = False,
    stop_after: int | None = None,
    progress: bool = True,
) -> tuple[RiskField, list[dict]]:
    """Train a RiskField; returns the **best** model (lowest val MSE, else last) and history.

    Args:
        checkpoint_dir: where ``last/`` (every epoch) and ``best/`` are written.
        resume: continue from ``checkpoint_dir/last`` if it exists.
        stop_after: stop after this epoch (1-based; simulates an interruption in tests).
    """
    if len(train_set) == 0:
        raise ValueError("empty training set")
    model = RiskField(model_cfg, rngs=nnx.Rngs(cfg.seed))
    graphdef, params = nnx.split(model, nnx.Param)
    steps_per_epoch = _steps_per_epoch(len(train_set), cfg.batch_size)
    tx = _optimizer(cfg, cfg.epochs * steps_per_epoch)
    opt_state = tx.init(params)
    key = jax.random.key(cfg.seed)
    meta = dict(
        model=model_cfg.to_dict(),
        train=dataclasses.asdict(cfg),
        epoch=0,
        best_val=float("inf"),
        history=[],
    )
    last = best = best_params = None
    if checkpoint_dir:
        last, best = os.path.join(checkpoint_dir, "last"), os.path.join(checkpoint_dir, "best")
        if resume and os.path.isdir(last):
            (params, opt_state), meta = _restore(last, (params, opt_state))
            if meta["model"] != model_cfg.to_dict() or meta["train"] != dataclasses.asdict(cfg):
                raise ValueError(f"{last}: checkpoint was trained with another config")
            if os.path.isdir(best):
                (best_params, _), _ = _restore(best, (params, opt_state))

    def loss_fn(params, held, scene, target, step):
        net = nnx.merge(graphdef, params)
        pred = net.pairs(held, scene, rngs=nnx.Rngs(dropout=jax.random.fold_in(key, step)))
        return jnp.mean(jnp.square(pred - target))

    @jax.jit
    def train_step(params, opt_state, held, scene, target, step):
        loss, grads = jax.value_and_grad(loss_fn)(params, held, scene, target, step)
        updates, opt_state = tx.update(grads, opt_state, params)
        return optax.apply_updates(params, updates), opt_state, loss

    @jax.jit
    def eval_loss(params, held, scene, target):
        pred = nnx.merge(graphdef, params).pairs(held, scene)
        return jnp.sum(jnp.square(pred - target)), pred.size

    def validate(params):
        if val_set is None or len(val_set) == 0:
            return None
        total, count = 0.0, 0
        for i in range(0, len(val_set), 4096):
            s, c = eval_loss(
                params,
                val_set.held[i : i + 4096],
                val_set.scene[i : i + 4096],
                val_set.target[i : i + 4096],
            )
            total, count = total + float(s), count + int(c)
        return total / count

    history = meta["history"]
    bar = tqdm(range(meta["epoch"] + 1, cfg.epochs + 1), desc="epochs", disable=not progress)
    for epoch in bar:
        losses = []
        for i, rows in enumerate(_batches(len(train_set), cfg.batch_size, cfg.seed, epoch)):
            step = (epoch - 1) * steps_per_epoch + i
            params, opt_state, loss = train_step(
                params,
                opt_state,
                train_set.held[rows],
                train_set.scene[rows],
                train_set.target[rows],
                step,
            )
            losses.append(float(loss))
        val = validate(params)
        history.append(dict(epoch=epoch, train_mse=float(np.mean(losses)), val_mse=val))
        bar.set_postfix(train=f"{np.mean(losses):.2e}", val="-" if val is None else f"{val:.2e}")
        meta.update(epoch=epoch, history=history)
        improved = val is not None and val < meta["best_val"]
        if improved:
            meta["best_val"] = val
        if checkpoint_dir:
            _save(last, (params, opt_state), meta)
            if improved or val is None:
                _save(best, (params, opt_state), meta)
        if improved or val is None:
            best_params = params
        if stop_after is not None and epoch >= stop_after:
            break
    nnx.update(model, params if best_params is None else best_params)
    return model, history

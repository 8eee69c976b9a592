"""Likelihood training with optax: a :class:`TrainState` pytree and jitted module-level steps.

AdamW on a cosine schedule with gradient clipping at a global norm, MSE on control values
(the original recipe). Keys are split by purpose once (:func:`keys`): parameter init,
dropout (``fold_in(dropout, step)`` inside :func:`train_step`) and data order
(``fold_in(shuffle, epoch)``), so resuming from ``last/`` after epoch e continues exactly
as an uninterrupted run would. Checkpoints (``best/``, ``last/``) are written by
:mod:`.checkpoints`.
"""

import dataclasses
import functools
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import nnx

from jaxrisk.core.likelihood import RiskField, RiskFieldConfig
from jaxrisk.core.nn import Network
from jaxrisk.train import checkpoints
from jaxrisk.train.dataset import PairSet
from jaxrisk.writers.progress import bar


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings (saved with every checkpoint and in the trained bundle).

    ``patience``: stop after this many epochs without a better validation MSE (None: run
    every epoch); the best epoch is kept either way.
    """

    epochs: int = 50
    batch_size: int = 65536
    learning_rate: float = 1e-3
    weight_decay: float = 1e-4
    clip_norm: float = 1.0
    seed: int = 0
    patience: int | None = None

    def __post_init__(self):
        check_schedule(self, "TrainConfig.", ("epochs", "batch_size"))
        if not self.learning_rate > 0:
            raise ValueError(f"TrainConfig.learning_rate must be > 0, got {self.learning_rate}")

    @classmethod
    def paper(cls) -> "TrainConfig":
        """The original: AdamW 1e-3, weight decay 1e-4, cosine over 50 epochs, batch 65,536."""
        return cls()

    @classmethod
    def synthetic(cls) -> "TrainConfig":
        """For the synthetic world's few thousand pairs (the embedded default)."""
        return cls(epochs=150, batch_size=256, learning_rate=2e-3, weight_decay=1e-2)

    @classmethod
    def smoke(cls) -> "TrainConfig":
        return cls(epochs=2, batch_size=16, learning_rate=1e-3)


def keys(seed: int) -> dict[str, jax.Array]:
    """The run's PRNG keys by purpose: ``init``, ``dropout`` and ``shuffle``."""
    init, dropout, shuffle = jax.random.split(jax.random.key(seed), 3)
    return dict(init=init, dropout=dropout, shuffle=shuffle)


@functools.cache  # one object per (config, steps): jitted steps keyed on it stay cached
def optimizer(cfg: TrainConfig, steps: int) -> optax.GradientTransformation:
    """AdamW on a cosine schedule over ``steps``, after clipping at the global norm."""
    schedule = optax.cosine_decay_schedule(cfg.learning_rate, decay_steps=max(steps, 1))
    return optax.chain(
        optax.clip_by_global_norm(cfg.clip_norm),
        optax.adamw(schedule, weight_decay=cfg.weight_decay),
    )


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class TrainState:
    """Everything a training step changes, as one pytree.

    Attributes:
        step: updates done so far (int32 scalar).
        params: the likelihood's parameters.
        opt_state: the optimizer's state.
        graphdef: the network's graph (static).
        tx: the optimizer (static).
    """

    step: jax.Array
    params: nnx.State
    opt_state: optax.OptState
    graphdef: nnx.GraphDef = field(metadata=dict(static=True))
    tx: optax.GradientTransformation = field(metadata=dict(static=True))

    @classmethod
    def create(cls, model: RiskField, tx: optax.GradientTransformation) -> "TrainState":
        graphdef, params = nnx.split(model, nnx.Param)
        return cls(jnp.zeros((), jnp.int32), params, tx.init(params), graphdef, tx)

    def model(self) -> RiskField:
        return nnx.merge(self.graphdef, self.params)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Batch:
    """Training rows: unit features ``held[B, c]``, ``scene[B, c]``, targets ``[B, n]``."""

    held: jax.Array
    scene: jax.Array
    target: jax.Array


def _loss(params, graphdef, batch: Batch, dropout_key) -> jax.Array:
    net = nnx.merge(graphdef, params)
    pred = net.pairs(batch.held, batch.scene, rngs=nnx.Rngs(dropout=dropout_key))
    return jnp.mean(jnp.square(pred - batch.target))


@functools.partial(jax.jit, donate_argnums=0)
def train_step(
    state: TrainState, batch: Batch, dropout_key: jax.Array
) -> tuple[TrainState, jax.Array]:
    """One AdamW update on a batch; returns the new state and the batch's MSE.

    ``state`` is donated (its buffers are reused for the new one); dropout draws from
    ``fold_in(dropout_key, state.step)``.
    """
    key = jax.random.fold_in(dropout_key, state.step)
    loss, grads = jax.value_and_grad(_loss)(state.params, state.graphdef, batch, key)
    updates, opt_state = state.tx.update(grads, state.opt_state, state.params)
    params = optax.apply_updates(state.params, updates)
    return dataclasses.replace(state, step=state.step + 1, params=params, opt_state=opt_state), loss


@jax.jit
def eval_step(network: Network, batch: Batch) -> tuple[jax.Array, jax.Array]:
    """Sum of squared control-value errors on a batch, without dropout, and its size."""
    pred = network.module().pairs(batch.held, batch.scene)
    return jnp.sum(jnp.square(pred - batch.target)), jnp.asarray(pred.size)


def _rows(pairs: PairSet, rows) -> Batch:
    return Batch(pairs.held[rows], pairs.scene[rows], pairs.target[rows])


def validate(state: TrainState, pairs: PairSet | None, chunk: int = 4096) -> float | None:
    """Mean squared error on ``pairs`` (None when there are none)."""
    if pairs is None or len(pairs) == 0:
        return None
    total, count = 0.0, 0
    network = Network(state.params, state.graphdef)
    for i in range(0, len(pairs), chunk):
        s, c = eval_step(network, _rows(pairs, slice(i, i + chunk)))
        total, count = total + float(s), count + int(c)
    return total / count


PARAMETER_BYTES = 16  # a parameter in training: its value, gradient and two Adam moments
# a row's share of a step's working memory, 32 KiB + 320 bytes per feature: XLA's memory
# analysis of train_step (float32, 2 blocks) gives 52 / 119 / 357 KB a row at c = 64 / 256 / 1024
ROW_BYTES, ROW_BYTES_PER_FEATURE = 32 * 1024, 320


def check_training_budget(
    model_cfg: RiskFieldConfig, cfg: TrainConfig, rows: int, members: int = 1
):
    """Refuse training whose parameters and one step's activations (``min(batch_size,
    rows)`` rows, ``members`` networks at once) would exceed the memory budget."""
    from jaxrisk.core.budget import check_budget

    shapes = nnx.state(nnx.eval_shape(lambda: RiskField(model_cfg, rngs=nnx.Rngs(0))))
    params = sum(int(np.prod(x.shape)) for x in jax.tree.leaves(shapes))
    batch = min(cfg.batch_size, max(rows, 1))
    per_row = (ROW_BYTES + ROW_BYTES_PER_FEATURE * model_cfg.features) * model_cfg.layers / 2
    check_budget(
        f"--ensemble {members} × (a network of {params:,} parameters + --batch-size {batch:,} "
        "rows a step)",
        members * (params * PARAMETER_BYTES + batch * per_row),
        "fewer members or a smaller --batch-size",
    )


def epoch_order(shuffle_key: jax.Array, epoch: int, n: int, batch: int) -> list[np.ndarray]:
    """The rows of each step of ``epoch``: a permutation drawn from ``(shuffle key, epoch)``."""
    order = np.asarray(jax.random.permutation(jax.random.fold_in(shuffle_key, epoch), n))
    size = min(batch, n)
    return [order[i * size : (i + 1) * size] for i in range(max(1, n // batch))]


def check_schedule(cfg, owner: str, counts: tuple[str, ...]) -> None:
    """The counts of a learner's settings ``cfg`` (ints ≥ 1) and its ``patience`` (an int
    ≥ 1 or None), each error naming ``owner + field`` — one rule for every learner here."""
    for name in counts:
        value = getattr(cfg, name)
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{owner}{name} must be an int ≥ 1, got {value!r}")
    p = cfg.patience
    if p is not None and (isinstance(p, bool) or not isinstance(p, int) or p < 1):
        raise ValueError(f"{owner}patience must be an int ≥ 1 or None, got {p!r}")


def stalled(history: list[float], patience: int | None) -> bool:
    """Whether ``patience`` epochs have passed since the best (lowest) validation loss of
    ``history`` (None: never) — the early stop of every learner trained here."""
    if patience is None or not history:
        return False
    return len(history) - 1 - int(np.argmin(history)) >= patience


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
    key = keys(cfg.seed)
    steps_per_epoch = max(1, len(train_set) // cfg.batch_size)
    tx = optimizer(cfg, cfg.epochs * steps_per_epoch)
    state = TrainState.create(RiskField(model_cfg, rngs=nnx.Rngs(key["init"])), tx)
    run = dict(model=model_cfg.to_dict(), train=dataclasses.asdict(cfg))
    meta = dict(run, epoch=0, best_val=None, history=[])
    best_params = None
    if checkpoint_dir and resume and checkpoints.exists(checkpoint_dir, "last"):
        state, meta = checkpoints.restore_state(checkpoint_dir, "last", state)
        if {k: meta.get(k) for k in run} != run:
            raise ValueError(f"{checkpoint_dir}/last: checkpoint was trained with another config")
        if checkpoints.exists(checkpoint_dir, "best"):
            best_params = checkpoints.restore_state(checkpoint_dir, "best", state)[0].params
    history = meta["history"]
    epochs = bar(range(meta["epoch"] + 1, cfg.epochs + 1), desc="epochs", enabled=progress)
    for epoch in epochs:
        losses = []
        for rows in epoch_order(key["shuffle"], epoch, len(train_set), cfg.batch_size):
            state, loss = train_step(state, _rows(train_set, rows), key["dropout"])
            losses.append(float(loss))
        val = validate(state, val_set)
        history.append(dict(epoch=epoch, train_mse=float(np.mean(losses)), val_mse=val))
        epochs.set_postfix(
            train_mse=float(np.mean(losses)), **({} if val is None else {"val_mse": val})
        )
        improved = val is None or meta["best_val"] is None or val < meta["best_val"]
        meta.update(epoch=epoch, history=history, best_val=val if improved else meta["best_val"])
        if improved:
            best_params = jax.device_get(state.params)  # a copy: the state is donated
        if checkpoint_dir:
            checkpoints.save_checkpoint(checkpoint_dir, "last", state, meta)
            if improved:
                checkpoints.save_checkpoint(checkpoint_dir, "best", state, meta)
        if stop_after is not None and epoch >= stop_after:
            break
        if val is not None and stalled([h["val_mse"] for h in history], cfg.patience):
            break
    return nnx.merge(state.graphdef, jax.device_put(best_params)), history

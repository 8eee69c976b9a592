"""Adapting a trained likelihood to new demonstrations without forgetting the old ones.

The network continues from the bundle's weights on the new pairs' Bézier-CDF targets.
Two things keep what it knew (both measured, docs/adaptation.md):

- **replay**: every epoch mixes ``replay × (new rows)`` rows drawn from the bundle's
  replay sample of its own training pairs into the batches;
- **anchor** (L2-SP): ``anchor · Σ (θ − θ_bundle)²`` is added to the loss, pulling every
  weight towards the bundle's (in place of weight decay towards 0).

Adam on a cosine schedule, gradient clipping, no dropout unless ``AdaptConfig.dropout``
(measured: as good, and its random bits cost 2 s of compilation); one jitted epoch (a
``lax.scan`` over its steps), compiled once.
"""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import nnx

from jaxrisk.core.likelihood import RiskField
from jaxrisk.core.nn import Network
from jaxrisk.train.adapt_config import AdaptConfig
from jaxrisk.train.dataset import PairSet
from jaxrisk.train.fit import Batch, TrainState, keys
from jaxrisk.writers.progress import bar


def anchored_loss(params, base, graphdef, batch: Batch, anchor, key) -> jax.Array:
    net = nnx.merge(graphdef, params)
    rngs = None if key is None else nnx.Rngs(dropout=key)  # None: no dropout
    pred = net.pairs(batch.held, batch.scene, rngs=rngs)
    drift = sum(
        jnp.sum(jnp.square(p - q))
        for p, q in zip(jax.tree.leaves(params), jax.tree.leaves(base), strict=True)
    )
    return jnp.mean(jnp.square(pred - batch.target)) + anchor * drift


def _adapt_update(state: TrainState, base, batch: Batch, anchor, dropout_key):
    key = None if dropout_key is None else jax.random.fold_in(dropout_key, state.step)
    loss, grads = jax.value_and_grad(anchored_loss)(
        state.params, base, state.graphdef, batch, anchor, key
    )
    updates, opt_state = state.tx.update(grads, state.opt_state, state.params)
    params = optax.apply_updates(state.params, updates)
    return dataclasses.replace(state, step=state.step + 1, params=params, opt_state=opt_state), loss


@functools.partial(jax.jit, donate_argnums=0)
def adapt_epoch(state: TrainState, base, batches: Batch, anchor, dropout_key):
    """One epoch: Adam updates of MSE + ``anchor``·‖θ − base‖² over ``batches``
    (``[steps, rows, …]``) in one ``lax.scan`` (``state`` donated); returns the new state
    and the epoch's mean loss."""
    step = lambda st, batch: _adapt_update(st, base, batch, anchor, dropout_key)  # noqa: E731
    state, losses = jax.lax.scan(step, state, batches)
    return state, jnp.mean(losses)


@jax.jit
def _squared_error(network: Network, batch: Batch, count) -> jax.Array:
    """Summed squared control-value error of the first ``count`` rows (the rest pad)."""
    pred = network.module().pairs(batch.held, batch.scene)
    err = jnp.sum(jnp.square(pred - batch.target), axis=-1)
    return jnp.sum(jnp.where(jnp.arange(err.shape[0]) < count, err, 0.0))


def mse(model: RiskField, pairs: PairSet | None, chunk: int = 512) -> float | None:
    """Mean squared control-value error of ``model`` on ``pairs`` (None: no pairs), in
    padded chunks of one shape (one compilation whatever the row count)."""
    if pairs is None or len(pairs) == 0:
        return None
    network, total = Network.of(model), 0.0
    for i in range(0, len(pairs), chunk):
        rows = [np.asarray(a[i : i + chunk]) for a in (pairs.held, pairs.scene, pairs.target)]
        count = len(rows[0])
        rows = [np.pad(a, ((0, chunk - count), (0, 0))) for a in rows]
        total += float(_squared_error(network, Batch(*rows), count))
    return total / (len(pairs) * pairs.target.shape[1])


def adapt_likelihood(
    model: RiskField,
    new: PairSet,
    replay: PairSet | None = None,
    cfg: AdaptConfig = AdaptConfig(),
    *,
    progress: bool = True,
) -> tuple[RiskField, list[dict]]:
    """Continue training ``model`` on ``new`` rows, keeping what it knew.

    Args:
        model: the bundle's likelihood (not modified).
        new: the new demonstrations' rows (:func:`jaxrisk.train.dataset.build_pairs`).
        replay: rows of the bundle's own training pairs to mix in (None: anchor only).
        cfg: the settings.

    Returns:
        The adapted model (the last epoch's) and per-epoch ``loss`` (total, new and
        replayed rows together).

    Raises:
        ValueError: no new rows, or rows of another feature width or control count.
    """
    if len(new) == 0:
        raise ValueError("no new training rows to adapt on")
    c, n = model.cfg.features, model.cfg.controls
    for name, rows in (("new", new), ("replay", replay)):
        if rows is not None and (rows.held.shape[1:] != (c,) or rows.target.shape[1:] != (n,)):
            raise ValueError(
                f"{name} rows have features {rows.held.shape[1:]} and targets "
                f"{rows.target.shape[1:]}; the network takes ({c},) and ({n},)"
            )
    for name, rows in (("new", new), ("replay", replay)):
        bad = rows is not None and not all(
            np.isfinite(a).all() for a in (rows.held, rows.scene, rows.target)
        )
        if bad:
            raise ValueError(f"{name} rows hold NaN or inf features or targets")
    count = 0 if replay is None or cfg.replay == 0 else int(round(cfg.replay * len(new)))
    count = min(count, len(replay)) if count else 0
    total = len(new) + count
    steps = cfg.epochs * max(1, total // cfg.batch_size)
    tx = optax.chain(
        optax.clip_by_global_norm(cfg.clip_norm),
        optax.adam(optax.cosine_decay_schedule(cfg.learning_rate, decay_steps=max(steps, 1))),
    )
    graphdef, params = nnx.split(model, nnx.Param)
    device = jax.devices()[0]  # committed like every step's output: one compilation
    base = jax.device_put(jax.tree.map(jnp.copy, params), device)
    state = TrainState(jnp.zeros((), jnp.int32), params, tx.init(params), graphdef, tx)
    # a copy (the first step donates it: the model keeps its own arrays)
    state = jax.device_put(jax.tree.map(jnp.copy, state), device)
    dropout = keys(cfg.seed)["dropout"] if cfg.dropout else None
    rng = np.random.default_rng(cfg.seed)
    anchor = jnp.float32(cfg.anchor)
    per_epoch, size = max(1, total // cfg.batch_size), min(cfg.batch_size, total)
    losses = []
    for _ in bar(range(cfg.epochs), desc="adapt", enabled=progress):
        rows = new
        if count:
            rows = new.concat(replay.subset(rng.choice(len(replay), count, replace=False)))
        order = rng.permutation(total)[: per_epoch * size].reshape(per_epoch, size)
        batches = Batch(rows.held[order], rows.scene[order], rows.target[order])
        state, loss = adapt_epoch(state, base, batches, anchor, dropout)
        losses.append(loss)  # read at the end: the epochs are dispatched without waiting
    history = [dict(epoch=e, loss=float(v)) for e, v in enumerate(losses, start=1)]
    return nnx.merge(state.graphdef, state.params), history

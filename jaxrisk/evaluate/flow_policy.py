"""A generic learned baseline: a flow-matching policy on waypoints, conditioned on a set.

The paper's kind of baseline (a diffusion-style policy), without the demonstrator's
structure the structured policy (:mod:`.policy`) is given: it sees the same detections
(:func:`~jaxrisk.evaluate.policy.policy_inputs`, in the pick → place frame), encodes them
with a set encoder (one MLP per object, masked mean and max pooling: any number of
objects, order-free), and generates the whole path — ``waypoints`` points evenly spaced
by arc length, each as its displacement (along, lateral, metres) from the straight
line's point there — by conditional flow matching (rectified flow: a velocity field
trained on straight noise → data paths, integrated by Euler steps from Gaussian noise).
Targets are standardised by the training set's mean and spread. Trained with optax
AdamW, early stopping on the same held-out carries as every learner. The number of
samples averaged per scene is tuned on the protocol's tuning stream (never the test
scenes).
"""

import dataclasses
import functools
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import nnx

from jaxrisk.evaluate.policy import Demonstrations, frame_of, held_out, policy_inputs
from jaxrisk.evaluate.raters import resample
from jaxrisk.evaluate.scenes import evaluation_rng
from jaxrisk.train.fit import check_schedule, stalled
from jaxrisk.writers.progress import bar


@dataclass(frozen=True)
class FlowPolicyConfig:
    """Size, training and sampling of the flow policy.

    Attributes:
        objects: detections read; waypoints: path points generated.
        width: the set encoder's width; hidden: the velocity field's width.
        epochs, patience: the most epochs and the early stop (None: every epoch).
        steps: Euler steps of a sample; samples: samples averaged per scene (tuned).
    """

    objects: int = 8
    waypoints: int = 16
    width: int = 128
    hidden: int = 256
    epochs: int = 400
    patience: int | None = 40
    batch_size: int = 128
    learning_rate: float = 1e-3
    weight_decay: float = 1e-4
    steps: int = 16
    samples: int = 1
    seed: int = 0

    def __post_init__(self):
        counts = ("objects", "waypoints", "width", "hidden", "epochs", "batch_size", "steps")
        check_schedule(self, "flow policy ", (*counts, "samples"))
        if self.waypoints < 3:
            raise ValueError(f"flow policy waypoints must be ≥ 3, got {self.waypoints}")


class Statistic(nnx.Variable):
    """A fixed statistic of the training targets (saved with the model, never trained)."""


class FlowPolicy(nnx.Module):
    """Set encoder + velocity field ``v(x_t, t | objects)`` on standardised waypoints."""

    def __init__(self, cfg: FlowPolicyConfig, features: int, *, rngs: nnx.Rngs):
        self.cfg = cfg
        inputs, out = 7 + 2 * features, 2 * cfg.waypoints
        self.encoder = nnx.List(
            [nnx.Linear(inputs, cfg.width, rngs=rngs), nnx.Linear(cfg.width, cfg.width, rngs=rngs)]
        )
        self.field = nnx.List(
            [
                nnx.Linear(out + 16 + 2 * cfg.width + 1, cfg.hidden, rngs=rngs),
                nnx.Linear(cfg.hidden, cfg.hidden, rngs=rngs),
                nnx.Linear(cfg.hidden, cfg.hidden, rngs=rngs),
                nnx.Linear(cfg.hidden, out, rngs=rngs),
            ]
        )
        self.mean = Statistic(jnp.zeros(out))
        self.scale = Statistic(jnp.ones(out))

    def context(self, objects: jax.Array, mask: jax.Array) -> jax.Array:
        """``objects [B, K, 7 + 2c]``, ``mask [B, K]`` → ``[B, 2·width + 1]``."""
        h = objects
        for layer in self.encoder:
            h = jax.nn.gelu(layer(h))
        m = mask[..., None]
        count = jnp.maximum(m.sum(-2), 1.0)
        mean = (h * m).sum(-2) / count
        most = jnp.max(jnp.where(m > 0, h, -1e9), axis=-2)
        most = jnp.where(m.sum(-2) > 0, most, 0.0)
        length = objects[:, 0, 3:4] * (mask[:, :1] > 0)  # the line's length (0: no object)
        return jnp.concatenate([mean, most, length], -1)

    def velocity(self, x: jax.Array, t: jax.Array, context: jax.Array) -> jax.Array:
        """``x [B, 2W]`` at times ``t [B]`` → the velocity ``[B, 2W]``."""
        freq = 2.0 ** jnp.arange(8)
        emb = jnp.concatenate([jnp.sin(t[:, None] * freq), jnp.cos(t[:, None] * freq)], -1)
        h = jnp.concatenate([x, emb, context], -1)
        for layer in self.field[:-1]:
            h = jax.nn.gelu(layer(h))
        return self.field[-1](h)

    def sample(self, objects, mask, key: jax.Array) -> jax.Array:
        """Waypoint displacements ``[B, W, 2]`` (metres): Euler steps from noise."""
        cfg = self.cfg
        ctx = self.context(objects, mask)
        x = jax.random.normal(key, (objects.shape[0], 2 * cfg.waypoints))
        dt = 1.0 / cfg.steps
        for i in range(cfg.steps):
            t = jnp.full((x.shape[0],), i * dt)
            x = x + dt * self.velocity(x, t, ctx)
        y = x * self.scale[...] + self.mean[...]
        return y.reshape(-1, cfg.waypoints, 2)


def waypoint_targets(data: Demonstrations, waypoints: int) -> np.ndarray:
    """``[n, 2W]``: each carry's path at ``waypoints`` arc-length points, as displacements
    (along, lateral) from the straight line's points in the pick → place frame."""
    s = np.linspace(0.0, 1.0, waypoints)
    out = []
    for path in data.paths:
        start, goal = path[0], path[-1]
        along, normal, length = frame_of(start, goal)
        rel = resample(path, waypoints) - start
        out.append(np.stack([rel @ along - s * length, rel @ normal], -1).reshape(-1))
    return np.asarray(out, np.float32)


def _flow_loss(model, x, m, y, key):
    k0, k1 = jax.random.split(key)
    noise = jax.random.normal(k0, y.shape)
    t = jax.random.uniform(k1, (y.shape[0],))
    xt = (1 - t[:, None]) * noise + t[:, None] * y
    v = model.velocity(xt, t, model.context(x, m))
    return jnp.mean(jnp.square(v - (y - noise)))


@nnx.jit
def _flow_step(model, optimizer, x, m, y, key):
    loss, grads = nnx.value_and_grad(_flow_loss)(model, x, m, y, key)
    optimizer.update(model, grads)
    return loss


@functools.partial(nnx.jit, static_argnums=4)
def _validation_loss(model, x, m, y, draws: int):
    keys = jax.random.split(jax.random.key(0), draws)  # the same draws every epoch
    return jnp.mean(jax.vmap(lambda k: _flow_loss(model, x, m, y, k))(keys))


def train_flow_policy(
    features: int,
    cfg: FlowPolicyConfig,
    data: Demonstrations,
    *,
    validation: np.ndarray | None = None,
    demonstrations: int | None = None,
    progress: bool = True,
) -> tuple[FlowPolicy, dict]:
    """Train the flow policy on ``data`` (the structured policy's carries), holding out
    the carries flagged in ``validation`` (None: the default 10 %); returns the best
    (validation) model and a report."""
    y = waypoint_targets(data, cfg.waypoints)
    x, m = data.x[:, : cfg.objects], data.mask[:, : cfg.objects]
    held = held_out(data, validation, demonstrations, cfg.seed)
    val, tr = np.flatnonzero(held), np.flatnonzero(~held)
    if len(val) == 0 or len(tr) == 0:
        raise ValueError(
            f"{len(y)} demonstrations leave {len(tr)} to train and {len(val)} to validate on"
        )
    model = FlowPolicy(cfg, features, rngs=nnx.Rngs(cfg.seed))
    mean, scale = y[tr].mean(0), y[tr].std(0) + 1e-3
    model.mean[...], model.scale[...] = jnp.asarray(mean), jnp.asarray(scale)
    ys = (y - mean) / scale
    per_epoch = max(1, len(tr) // cfg.batch_size)
    tx = optax.adamw(
        optax.cosine_decay_schedule(cfg.learning_rate, cfg.epochs * per_epoch),
        weight_decay=cfg.weight_decay,
    )
    optimizer = nnx.Optimizer(model, tx, wrt=nnx.Param)
    rng = evaluation_rng(cfg.seed, 14)
    key = jax.random.key(cfg.seed)
    xv, mv, yv = jnp.asarray(x[val]), jnp.asarray(m[val]), jnp.asarray(ys[val])
    best, best_state, history = np.inf, nnx.state(model), []
    for epoch in bar(range(cfg.epochs), desc="flow policy epochs", enabled=progress):
        if stalled(history, cfg.patience):
            break
        perm = rng.permutation(tr)
        for i in range(per_epoch):
            b = perm[i * cfg.batch_size : (i + 1) * cfg.batch_size]
            step = jax.random.fold_in(key, epoch * per_epoch + i)
            _flow_step(model, optimizer, x[b], m[b], ys[b], step)
        v = float(_validation_loss(model, xv, mv, yv, 8))
        history.append(v)
        if v < best:
            best, best_state = v, jax.tree_util.tree_map(jnp.copy, nnx.state(model))
    nnx.update(model, best_state)
    report = dict(
        config=dataclasses.asdict(cfg),
        demonstrations=int(len(y)),
        validation=int(len(val)),
        best_val_loss=best,
        best_epoch=int(np.argmin(history)) + 1,
        epochs_run=len(history),
        validation_carries=sorted(int(i) for i in data.ids[val]),
    )
    return model, report


def flow_path(
    model: FlowPolicy, view, start, goal, z: float, seed: int = 0, samples: int | None = None
) -> np.ndarray:
    """The flow policy's path ``[waypoints, 3]`` from ``start`` to ``goal`` at height ``z``:
    the mean of ``samples`` samples (seeded; None: ``cfg.samples``), from the detections
    ``view``."""
    cfg = model.cfg
    samples = cfg.samples if samples is None else samples
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ValueError(f"flow policy samples must be an int ≥ 1, got {samples!r}")
    start, goal = np.asarray(start, np.float64)[:2], np.asarray(goal, np.float64)[:2]
    x, m = policy_inputs(view, start, goal, cfg.objects)
    objects = jnp.broadcast_to(jnp.asarray(x[None]), (samples, *x.shape))
    mask = jnp.broadcast_to(jnp.asarray(m[None]), (samples, *m.shape))
    d = np.asarray(_flow_samples(model, objects, mask, jax.random.key(seed))).mean(0)
    d[0] = d[-1] = 0.0  # it starts at the pick and ends at the place
    along, normal, length = frame_of(start, goal)
    s = np.linspace(0.0, 1.0, cfg.waypoints)[:, None]
    xy = start + (s * length + d[:, :1]) * along + d[:, 1:] * normal
    return np.concatenate([xy, np.full((len(xy), 1), z)], -1)


@nnx.jit
def _flow_samples(model, objects, mask, key):
    return model.sample(objects, mask, key)

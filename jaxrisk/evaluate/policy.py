"""A learned policy trained on the same demonstrations: the paper's DP / VLA analogue.

Behaviour cloning of the demonstrator's carries (the training recordings' episodes,
:func:`~jaxrisk.world.demonstrator.demonstrated`). The policy sees what the planners see:
each scene rendered by the same top-down camera (noisy depth, feature grid) and the
objects detected from that frame (:mod:`.detected`) — the held one is the detection at
the pick — never the simulator's boxes. Everything is put in the pick → place
frame (origin at the pick, x along the line), so the policy only has to learn the
lateral offset (metres) of the path at ``stations`` evenly spaced points along the line —
exactly how the demonstrator's paths are made (the strong, structured baseline). One MLP
per (object, station) gives that object's push there (:class:`Policy`); pushes are summed
(a set model: any number of objects, order-free). Trained with optax AdamW on MSE, 10 %
of the demonstrations held out: the best validation epoch is kept, and training stops
after ``patience`` epochs without a better one.
"""

import dataclasses
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import nnx

from jaxrisk.evaluate.detected import Detections, detect_objects
from jaxrisk.evaluate.raters import resample
from jaxrisk.evaluate.scenes import evaluation_rng
from jaxrisk.storage.shipped import DEFAULT_RECORDINGS
from jaxrisk.train.fit import check_schedule, stalled
from jaxrisk.world.demo_plan import scene_observation
from jaxrisk.world.demonstrator import demonstrated
from jaxrisk.world.sim import Box, World
from jaxrisk.writers.progress import bar


@dataclass(frozen=True)
class PolicyConfig:
    """Size and training of the policy.

    Attributes:
        objects: the detections it reads (nearest the line first); stations: path points.
        epochs: the most epochs; patience: stop after this many without a better
            validation loss (None: run every epoch).
    """

    objects: int = 8
    stations: int = 24
    hidden: int = 128
    epochs: int = 400
    patience: int | None = 40
    batch_size: int = 128
    learning_rate: float = 2e-3
    weight_decay: float = 1e-4
    seed: int = 0

    def __post_init__(self):
        check_schedule(self, "policy ", ("objects", "stations", "hidden", "epochs", "batch_size"))


class Policy(nnx.Module):
    """One MLP per (object, station) → that object's push on the path there (metres);
    pushes are summed over objects. Its input: the station's along-line distance to the
    object, the side of the line it is on and its lateral offset, the line's length, the
    object's size and the two features — the same at every station (equivariant along the
    line). The side is given as its own input: the demonstrator passes an object on the
    side away from it, so the push flips sign as the object crosses the line."""

    def __init__(self, cfg: PolicyConfig, features: int, *, rngs: nnx.Rngs):
        width = 7 + 2 * features
        self.cfg = cfg
        self.layers = nnx.List(
            [
                nnx.Linear(width, cfg.hidden, rngs=rngs),
                nnx.Linear(cfg.hidden, cfg.hidden, rngs=rngs),
                nnx.Linear(cfg.hidden, 1, rngs=rngs),
            ]
        )

    def __call__(self, objects: jax.Array, mask: jax.Array) -> jax.Array:
        """``objects [B, K, 7 + 2c]``, ``mask [B, K]`` → offsets ``[B, stations]``."""
        s = jnp.linspace(0.0, 1.0, self.cfg.stations)
        along, length = objects[..., 1], objects[..., 3]
        gap = s * length[..., None] - along[..., None]  # [B, K, S]
        side = jnp.sign(objects[..., 2:3])  # which side the object is: the push's sign
        rest = jnp.concatenate([side, objects[..., 2:]], -1)
        rest = jnp.broadcast_to(rest[..., None, :], (*gap.shape, rest.shape[-1]))
        x = jnp.concatenate([gap[..., None], rest], -1)
        for layer in self.layers[:-1]:
            x = jax.nn.gelu(layer(x))
        push = self.layers[-1](x)[..., 0]  # [B, K, S]
        return jnp.sum(push * mask[..., None], axis=-2)


def frame_of(start: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(along, normal, length) of the pick → place line."""
    line = np.asarray(goal, np.float64) - np.asarray(start, np.float64)
    length = max(float(np.linalg.norm(line)), 1e-6)
    along = line / length
    return along, np.array([-along[1], along[0]]), length


def policy_view(camera: World, boxes: list[Box], rng: np.random.Generator) -> Detections:
    """What the policy sees of ``boxes``: one frame of ``camera`` and its detections."""
    obs = scene_observation(camera, boxes, rng)
    return detect_objects(obs["depth"][0], obs["features"][0], obs["intrinsics"])


def policy_inputs(view: Detections, start, goal, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Objects ``[k, 7 + 2c]`` and their mask ``[k]`` from the detections ``view``: per
    detection other than the held one (the one at ``start``), nearest the line first, its
    along (as a fraction of the line and in metres) and lateral position, the line's
    length, its size (metres), its feature and the held object's (zeros if none is seen
    at the pick)."""
    start = np.asarray(start, np.float64)[:2]
    along, normal, length = frame_of(start, np.asarray(goal, np.float64)[:2])
    c = view.feature.shape[1]
    held = view.nearest(start)
    if held is not None and np.linalg.norm(view.centre[held] - start) > 0.05:
        held = None  # nothing seen at the pick
    held_feature = np.zeros(c, np.float32) if held is None else view.feature[held]
    rows = []
    for j in range(len(view)):
        if j == held:
            continue
        rel = view.centre[j] - start
        a, lat = rel @ along, rel @ normal
        rows.append((abs(lat), [a / length, a, lat, length, *view.size[j]], view.feature[j]))
    rows.sort(key=lambda r: r[0])
    out = np.zeros((k, 7 + 2 * c), np.float32)
    mask = np.zeros(k, np.float32)
    for i, (_, geo, f) in enumerate(rows[:k]):
        out[i] = np.concatenate([geo, f, held_feature])
        mask[i] = 1.0
    return out, mask


@dataclass
class Demonstrations:
    """The training carries as the policies learn them.

    Attributes:
        x, mask: each carry's inputs ``[n, k, 7 + 2c]`` / ``[n, k]`` (:func:`policy_inputs`
            of its scene as the camera saw it).
        offsets: ``[n, stations]`` the path's lateral offset at evenly spaced stations
            along the pick → place line (the structured policy's target).
        paths: ``[n, PATH_POINTS, 2]`` the path resampled by arc length (top view).
        ids: ``[n]`` each carry's number (two per recording, in order).
    """

    x: np.ndarray
    mask: np.ndarray
    offsets: np.ndarray
    paths: np.ndarray
    ids: np.ndarray


PATH_POINTS = 32


def demonstration_set(
    world: World,
    camera: World,
    recordings,
    cfg: PolicyConfig,
    progress: bool,
    demonstrations: int | None = None,
) -> Demonstrations:
    """The training carries of ``recordings`` (ids, two carries each, numbered in order),
    the first ``demonstrations`` of them (None: all), each scene seen by ``camera``."""
    rng = evaluation_rng(world.cfg.seed, 11)
    xs, masks, ys, paths, ids = [], [], [], [], []
    number = 0
    for r in bar(recordings, desc="demonstrations", enabled=progress):
        for ep in demonstrated(world, r)[-1]:
            number += 1
            if demonstrations is not None and number > demonstrations:
                break
            path = ep["path"]
            start, goal = path[0], path[-1]
            along, normal, length = frame_of(start, goal)
            s = np.linspace(0.0, 1.0, cfg.stations)
            t = (path - start) @ along / length
            lateral = (path - start) @ normal
            if np.any(np.diff(t) < -1e-9):
                continue  # not a monotone carry (never, for this demonstrator)
            view = policy_view(camera, ep["boxes"], rng)
            x, m = policy_inputs(view, start, goal, cfg.objects)
            xs.append(x), masks.append(m), ys.append(np.interp(s, t, lateral))
            paths.append(resample(path, PATH_POINTS)), ids.append(number - 1)
        if demonstrations is not None and number >= demonstrations:
            break
    return Demonstrations(
        np.stack(xs),
        np.stack(masks),
        np.stack(ys).astype(np.float32),
        np.stack(paths),
        np.array(ids),
    )


def validation_demonstrations(demonstrations: int, seed: int) -> np.ndarray:
    """``[demonstrations]`` bools: the 10 % (at least one) of the carries every learner
    holds out for early stopping — the same carries for the bundle and the policies."""
    order = evaluation_rng(seed, 12).permutation(demonstrations)
    held = np.zeros(demonstrations, bool)
    held[order[: max(1, demonstrations // 10)]] = True
    return held


def held_out(data: Demonstrations, validation, demonstrations: int | None, seed: int):
    """``[n]`` bools: which of ``data``'s carries are held out for early stopping
    (``validation`` over carry numbers; None: :func:`validation_demonstrations`)."""
    count = int(data.ids.max()) + 1 if demonstrations is None else demonstrations
    if validation is None:
        validation = validation_demonstrations(count, seed)
    return np.asarray(validation, bool)[data.ids]


def _policy_loss(model, x, m, y):
    return jnp.mean(jnp.square(model(x, m) - y))


@nnx.jit
def _policy_step(model, optimizer, x, m, y):
    loss, grads = nnx.value_and_grad(_policy_loss)(model, x, m, y)
    optimizer.update(model, grads)
    return loss


def train_policy(
    world: World,
    cfg: PolicyConfig = PolicyConfig(),
    *,
    camera: World | None = None,
    recordings=DEFAULT_RECORDINGS,
    demonstrations: int | None = None,
    validation: np.ndarray | None = None,
    data: Demonstrations | None = None,
    progress=True,
) -> tuple[Policy, dict]:
    """Behaviour-clone the demonstrator on the carries of ``recordings`` (ids, or n for
    ``0…n−1``), the first ``demonstrations`` of them (None: all), each scene seen by
    ``camera`` (None: the world's own); ``validation`` flags the carries held out for early
    stopping (None: :func:`validation_demonstrations`); ``data``: the carries, already
    seen (:func:`demonstration_set`; None: made here). Returns the best (validation)
    policy and a report (sizes, MSE, epochs run, the best epoch)."""
    if data is None:
        recordings = range(recordings) if isinstance(recordings, int) else list(recordings)
        data = demonstration_set(world, camera or world, recordings, cfg, progress, demonstrations)
    x, m, y, ids = data.x, data.mask, data.offsets, data.ids
    held = held_out(data, validation, demonstrations, cfg.seed)
    val, tr = np.flatnonzero(held), np.flatnonzero(~held)
    if len(val) == 0 or len(tr) == 0:
        raise ValueError(
            f"{len(y)} demonstrations leave {len(tr)} to train and {len(val)} to validate on"
        )
    n_val = len(val)
    rng = evaluation_rng(cfg.seed, 12, 1)
    model = Policy(cfg, world.cfg.features, rngs=nnx.Rngs(cfg.seed))
    steps = cfg.epochs * max(1, len(tr) // cfg.batch_size)
    tx = optax.adamw(
        optax.cosine_decay_schedule(cfg.learning_rate, steps), weight_decay=cfg.weight_decay
    )
    optimizer = nnx.Optimizer(model, tx, wrt=nnx.Param)
    best, best_state, history = np.inf, nnx.state(model), []
    for _ in bar(range(cfg.epochs), desc="policy epochs", enabled=progress):
        if stalled(history, cfg.patience):
            break
        perm = rng.permutation(tr)
        for i in range(max(1, len(tr) // cfg.batch_size)):
            b = perm[i * cfg.batch_size : (i + 1) * cfg.batch_size]
            _policy_step(model, optimizer, x[b], m[b], y[b])
        v = float(_policy_loss(model, x[val], m[val], y[val]))
        history.append(v)
        if v < best:
            best, best_state = v, jax.tree_util.tree_map(jnp.copy, nnx.state(model))
    nnx.update(model, best_state)
    report = dict(
        config=dataclasses.asdict(cfg),
        demonstrations=int(len(y)),
        validation=int(n_val),
        best_val_mse=best,
        best_epoch=int(np.argmin(history)) + 1,
        epochs_run=len(history),
        validation_carries=sorted(int(i) for i in ids[val]),
        offset_rms=float(np.sqrt(np.mean(np.square(y[val])))),
    )
    return model, report


def policy_path(policy: Policy, view: Detections, start, goal, z: float) -> np.ndarray:
    """The policy's path ``[stations, 3]`` from ``start`` to ``goal`` (``[2]``) at height
    ``z``, from the detections ``view`` of the scene (the held object at ``start``)."""
    cfg = policy.cfg
    start, goal = np.asarray(start, np.float64)[:2], np.asarray(goal, np.float64)[:2]
    x, m = policy_inputs(view, start, goal, cfg.objects)
    offset = np.asarray(policy(jnp.asarray(x[None]), jnp.asarray(m[None])))[0].astype(np.float64)
    offset[0] = offset[-1] = 0.0  # it starts at the pick and ends at the place
    along, normal, length = frame_of(start, goal)
    s = np.linspace(0.0, 1.0, cfg.stations)[:, None]
    xy = start + s * length * along + offset[:, None] * normal
    return np.concatenate([xy, np.full((len(xy), 1), z)], -1)

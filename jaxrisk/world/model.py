"""The synthetic world's world model in JAX: a scene and candidate actions → imagined frames.

A planner on imagined frames asks a world model what the camera would see if the held object
moved along each candidate: :func:`imagine` answers for ``N`` candidates × ``T`` steps in
one vmapped, pure program (jit it, or call it inside a planner's jit) — the feature grid,
the depth image and the held object's position of every step — the way
:meth:`jaxrisk.world.sim.World.render` and :meth:`~jaxrisk.world.sim.World.frame_features`
render one frame in NumPy (equal where both apply, without noise). Boxes may move on their
own (a person's hand, a second arm: a velocity each), and the held object follows the
actions. It stands in for a learned world model: a planner sees only its frames, never the
boxes. ``imperfection`` adds what prediction error does — feature noise, a blurred depth
image, frames that lag the actions.

    frames = imagine(state, actions, camera)          # actions [N, T, 2]: (dx, dy) per step
    batch = FrameBatch(frames.features, frames.depth, held, camera.intrinsics,
                       frames.held_position[:, :, None])
"""

from collections.abc import Callable
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from jaxrisk.core.geometry import unit


@jax.tree_util.register_static
@dataclass(frozen=True)
class Camera:
    """The world's top-down camera and grid (static: it shapes the program).

    Attributes:
        height, width: depth image size in pixels.
        stride: feature-grid cell in pixels (cells sample the object under their centre).
        focal: focal length in pixels (principal point at the image centre).
        table_depth: the table plane's depth, metres.
    """

    height: int = 96
    width: int = 128
    stride: int = 8
    focal: float = 110.0
    table_depth: float = 1.0

    @property
    def intrinsics(self) -> np.ndarray:
        return np.array([self.focal, self.focal, self.width / 2, self.height / 2], np.float32)

    @classmethod
    def of(cls, world) -> "Camera":
        """The camera of a :class:`~jaxrisk.world.sim.World`."""
        c = world.cfg
        return cls(c.height, c.width, c.stride, c.focal, c.camera_height)


@jax.tree_util.register_static
@dataclass(frozen=True)
class Imperfection:
    """What a learned world model gets wrong, to see what it costs a planner.

    Attributes:
        feature_noise: σ of Gaussian noise on each unit feature cell (re-normalised after).
        depth_blur: σ in pixels of a Gaussian blur of the depth image (0: none).
        lag: steps the imagined frames trail the actions (the first ``lag`` frames repeat
            the starting scene).
    """

    feature_noise: float = 0.0
    depth_blur: float = 0.0
    lag: int = 0

    def __post_init__(self):
        for name in ("feature_noise", "depth_blur"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and 0 <= v < np.inf):
                raise ValueError(f"Imperfection.{name} must be a finite number ≥ 0, got {v!r}")
        if not isinstance(self.lag, int) or isinstance(self.lag, bool) or self.lag < 0:
            raise ValueError(f"Imperfection.lag must be an int ≥ 0, got {self.lag!r}")


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class SceneState:
    """A tabletop scene: ``K`` boxes on the table, one of them held (a pytree of arrays).

    Attributes:
        center: ``[K, 2]`` box centres (x, y) in the camera frame, metres.
        size: ``[K, 3]`` (sx, sy, height), metres.
        lift: ``[K]`` height above the table, metres (the held box is carried).
        velocity: ``[K, 2]`` m/step of boxes that move on their own (0: static; the held
            box's is ignored: it follows the actions).
        feature: ``[K + 1, c]`` unit features: the table's (row 0), then each box's.
        held: ``[]`` int, index of the held box.
    """

    center: jax.Array
    size: jax.Array
    lift: jax.Array
    velocity: jax.Array
    feature: jax.Array
    held: jax.Array = field(default_factory=lambda: jnp.asarray(0, jnp.int32))

    @classmethod
    def of(
        cls, world, boxes, held: int, rng=None, velocity=None, slots: int | None = None
    ) -> "SceneState":
        """The state of ``boxes`` (:class:`~jaxrisk.world.sim.Box`) in ``world``, each
        object's feature one view of its category (``rng``; None: the category's mean
        signature, unit). ``slots``: pad to that many boxes with empty ones (no size, far
        off the table: they show nowhere), so scenes of different sizes share one compiled
        planner."""
        cats = np.array([world.table] + [b.category for b in boxes])
        if rng is None:
            feat = unit(np.asarray(world.signature[cats], np.float64)).astype(np.float32)
        else:
            feat = world.feature(cats, rng)
        k = len(boxes)
        vel = np.zeros((k, 2), np.float32) if velocity is None else np.asarray(velocity)
        center = np.array([b.center for b in boxes], np.float64).reshape(k, 2)
        size = np.array([b.size for b in boxes], np.float64).reshape(k, 3)
        lift = np.array([b.lift for b in boxes], np.float64).reshape(k)
        if slots is not None:
            if slots < k:
                raise ValueError(f"slots must be ≥ the {k} boxes, got {slots}")
            pad = slots - k
            center = np.concatenate([center, np.full((pad, 2), 1e3)])
            size = np.concatenate([size, np.zeros((pad, 3))])
            lift = np.concatenate([lift, np.zeros(pad)])
            vel = np.concatenate([vel, np.zeros((pad, 2), vel.dtype)])
            feat = np.concatenate([feat, np.repeat(feat[:1], pad, axis=0)])
        return cls(
            jnp.asarray(center, jnp.float32),
            jnp.asarray(size, jnp.float32),
            jnp.asarray(lift, jnp.float32),
            jnp.asarray(vel, jnp.float32),
            jnp.asarray(feat),
            jnp.asarray(held, jnp.int32),
        )


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Imagined:
    """Imagined frames of ``N`` candidates × ``T`` steps.

    Attributes:
        features: ``[N, T, h, w, c]`` unit feature grids.
        depth: ``[N, T, H, W]`` metres.
        held_position: ``[N, T, 3]`` the held box's top-face centre, camera frame.
        center: ``[N, T, K, 2]`` every box's centre after each action (for display; a
            planner ignores it).
    """

    features: jax.Array
    depth: jax.Array
    held_position: jax.Array
    center: jax.Array


def render(state: SceneState, camera: Camera, hide=-1) -> tuple[jax.Array, jax.Array]:
    """Depth ``[H, W]`` and instance mask ``[H, W]`` (box index + 1; 0 the table) of one
    scene: each pixel's ray meets the nearest box top it falls inside (the first box on
    ties, as the NumPy renderer); box ``hide`` (an index, −1: none) is left out."""
    h, w = camera.height, camera.width
    v, u = jnp.meshgrid(jnp.arange(h, dtype=jnp.float32), jnp.arange(w, dtype=jnp.float32),
                        indexing="ij")  # fmt: skip
    rx, ry = (u - w / 2) / camera.focal, (v - h / 2) / camera.focal  # rays at z = 1
    top = camera.table_depth - state.lift - state.size[:, 2]  # [K]
    x = rx[None] * top[:, None, None]  # [K, H, W]
    y = ry[None] * top[:, None, None]
    inside = (jnp.abs(x - state.center[:, 0, None, None]) <= state.size[:, 0, None, None] / 2) & (
        jnp.abs(y - state.center[:, 1, None, None]) <= state.size[:, 1, None, None] / 2
    )
    shown = (jnp.arange(top.shape[0]) != hide)[:, None, None]
    z = jnp.where(
        inside & shown & (top[:, None, None] < camera.table_depth), top[:, None, None], jnp.inf
    )
    nearest = jnp.argmin(z, axis=0)  # first of equals
    hit = jnp.isfinite(jnp.min(z, axis=0))
    depth = jnp.where(hit, jnp.min(z, axis=0), camera.table_depth)
    return depth, jnp.where(hit, nearest + 1, 0).astype(jnp.int32)


def grid_features(state: SceneState, mask: jax.Array, camera: Camera) -> jax.Array:
    """``[h, w, c]``: the feature of the object under each cell's centre pixel."""
    s = camera.stride
    return state.feature[mask[s // 2 :: s, s // 2 :: s]]


def _blurred(depth: jax.Array, sigma: float) -> jax.Array:
    """A separable Gaussian blur of ``depth [H, W]`` with edge padding."""
    r = max(1, int(np.ceil(3 * sigma)))
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    k = jnp.asarray(k / k.sum(), depth.dtype)
    pad = jnp.pad(depth, r, mode="edge")
    rows = jax.vmap(lambda row: jnp.convolve(row, k, mode="valid"))(pad)
    return jax.vmap(lambda col: jnp.convolve(col, k, mode="valid"), in_axes=1, out_axes=1)(rows)


def step_states(state: SceneState, actions: jax.Array) -> SceneState:
    """The scene after each of ``T`` actions ``[T, 2]`` (the held box's (dx, dy) per step;
    ``[T, 3]`` also lifts it by −dz: the camera looks down): a state with ``[T, …]`` leaves."""
    t = jnp.arange(1, actions.shape[0] + 1, dtype=jnp.float32)
    moved = state.center[None] + t[:, None, None] * state.velocity[None]  # [T, K, 2]
    path = state.center[state.held] + jnp.cumsum(actions[:, :2], axis=0)  # [T, 2]
    is_held = jnp.arange(state.center.shape[0]) == state.held
    center = jnp.where(is_held[None, :, None], path[:, None], moved)
    lift = jnp.broadcast_to(state.lift, (actions.shape[0], *state.lift.shape))
    if actions.shape[-1] == 3:
        up = state.lift[state.held] - jnp.cumsum(actions[:, 2])
        lift = jnp.where(is_held[None], up[:, None], lift)
    n = actions.shape[0]
    return SceneState(
        center,
        jnp.broadcast_to(state.size, (n, *state.size.shape)),
        lift,
        jnp.broadcast_to(state.velocity, (n, *state.velocity.shape)),
        jnp.broadcast_to(state.feature, (n, *state.feature.shape)),
        jnp.broadcast_to(state.held, (n,)),
    )


def imagine(
    state: SceneState,
    actions: jax.Array,
    camera: Camera = Camera(),
    imperfection: Imperfection = Imperfection(),
    key: jax.Array | None = None,
    show_held: bool = False,
) -> Imagined:
    """The frames of ``N`` candidate action sequences from one scene.

    Args:
        state: the scene now.
        actions: ``[N, T, 2]`` (or ``[N, T, 3]``) the held box's displacement per step.
        camera: the camera and feature grid.
        imperfection: prediction error to add (none by default).
        key: PRNG key for ``imperfection.feature_noise`` (needed when it is > 0).
        show_held: False (default): the frames show the scene around the held object, as if
            it were not there (nothing hides under it, and its own cells are not scored);
            True: it is rendered as the camera sees it, its pixels invalid (depth 0), as the
            demo's frames are.

    Returns:
        :class:`Imagined` ``[N, T, …]``: frame ``t`` shows the scene after action ``t``.
    """
    if actions.ndim != 3 or actions.shape[-1] not in (2, 3):
        raise ValueError(f"actions must have shape [N, T, 2 or 3], got {actions.shape}")
    if imperfection.feature_noise > 0 and key is None:
        raise ValueError("imperfection.feature_noise > 0 needs a key")

    def frame(one: SceneState):
        depth, mask = render(one, camera, -1 if show_held else one.held)
        if imperfection.depth_blur > 0:
            depth = _blurred(depth, imperfection.depth_blur)
        if show_held:  # the held object's own pixels are not scene: invalid
            depth = jnp.where(mask == one.held + 1, 0.0, depth)
        return grid_features(one, mask, camera), depth

    def held_position(one: SceneState):
        top = camera.table_depth - one.lift[one.held] - one.size[one.held, 2]
        return jnp.concatenate([one.center[one.held], top[None]])

    steps = actions.shape[1]

    def candidate(a):
        states = step_states(state, a)  # after each action
        # hidden, the held box shapes no pixel: its frames are the scene's own motion, the
        # same for every candidate (vmap computes them once, whatever N is)
        shown = states if show_held else step_states(state, jnp.zeros_like(a))
        if imperfection.lag:  # frame t shows the scene after action t − lag (the start before)
            both = jax.tree.map(lambda s0, s: jnp.concatenate([s0[None], s]), state, shown)
            index = jnp.maximum(jnp.arange(1, steps + 1) - imperfection.lag, 0)
            shown = jax.tree.map(lambda x: x[index], both)
        feats, depth = jax.vmap(frame)(shown)
        return feats, depth, jax.vmap(held_position)(states), states.center

    feats, depth, pos, center = jax.vmap(candidate)(actions)
    if imperfection.feature_noise > 0:
        feats = unit(feats + imperfection.feature_noise * jax.random.normal(key, feats.shape))
    return Imagined(feats, depth, pos, center)


def world_model(
    camera: Camera = Camera(),
    imperfection: Imperfection = Imperfection(),
    seed: int = 0,
    show_held: bool = False,
) -> Callable:
    """:func:`imagine` of one candidate, the form :mod:`jaxrisk.plan.imagined` plans with:
    ``(state, controls[T, d]) -> (features [T, h, w, c], depth [T, H, W], held_position
    [T, 3])``; feature noise (if any) is drawn from ``seed``."""
    key = jax.random.key(seed) if imperfection.feature_noise > 0 else None

    def model(state: SceneState, controls: jax.Array):
        f = imagine(state, controls[None], camera, imperfection, key, show_held)
        return f.features[0], f.depth[0], f.held_position[0]

    return model


def advance(state: SceneState, action) -> SceneState:
    """The scene after one action ``[2]`` (or ``[3]``): the held box moved by it, every other
    box by its velocity — what executing it in the synthetic world does."""
    one = step_states(state, jnp.asarray(action, jnp.float32)[None])
    return jax.tree.map(lambda x: x[0], one)

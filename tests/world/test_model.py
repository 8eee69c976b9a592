"""The world model in JAX: equal to the NumPy renderer where both apply; moving boxes,
the held box following the actions, imperfections; jit and vmap."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrisk.world.model import (
    Camera,
    Imperfection,
    SceneState,
    imagine,
    render,
    world_model,
)
from jaxrisk.world.sim import Box, World, WorldConfig


class NoNoise:
    """A generator whose draws add nothing: the NumPy renderer without noise."""

    def normal(self, size=None, **_):
        return np.zeros(size)

    def uniform(self, size=None, **_):
        return np.ones(size)


@pytest.fixture(scope="module")
def world():
    return World(WorldConfig(seed=3))


def _scene(world, seed=0):
    rng = np.random.default_rng(seed)
    boxes = world.scene(rng)
    boxes[0].lift = world.cfg.carry_height
    return boxes


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_frame_is_the_numpy_renderers(world, seed):
    boxes = _scene(world, seed)
    state = SceneState.of(world, boxes, held=0)
    camera = Camera.of(world)
    depth, mask = world.render(boxes, NoNoise())
    got_depth, got_mask = render(state, camera)
    np.testing.assert_allclose(np.asarray(got_depth), depth, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(np.asarray(got_mask), mask)
    # imagined frames show the scene around the held box (index 0) by default …
    still = jnp.zeros((1, 1, 2))
    frames = imagine(state, still, camera)
    depth, mask = world.render(boxes[1:], NoNoise())
    mask = np.where(mask > 0, mask + 1, 0)  # box ids of the full scene
    want = np.asarray(state.feature)[mask[4::8, 4::8]]
    np.testing.assert_allclose(np.asarray(frames.features[0, 0]), want, atol=1e-6)
    np.testing.assert_allclose(np.asarray(frames.depth[0, 0]), depth, atol=1e-6)
    # … or with it, its own pixels invalid (depth 0), as the demo scores them
    seen = imagine(state, still, camera, show_held=True)
    depth, mask = world.render(boxes, NoNoise())
    np.testing.assert_allclose(
        np.asarray(seen.depth[0, 0]), np.where(mask == 1, 0.0, depth), atol=1e-6
    )


def test_the_held_box_follows_the_actions_and_others_their_velocity(world):
    boxes = _scene(world)
    vel = np.zeros((len(boxes), 2), np.float32)
    vel[1] = (0.01, -0.02)
    state = SceneState.of(world, boxes, held=0, velocity=vel)
    actions = np.zeros((2, 5, 2), np.float32)
    actions[1, :, 0] = 0.03
    frames = imagine(state, jnp.asarray(actions), Camera.of(world))
    c0 = np.array([b.center for b in boxes])
    np.testing.assert_allclose(
        np.asarray(frames.center[1, :, 0, 0]), c0[0, 0] + 0.03 * np.arange(1, 6), atol=1e-6
    )
    np.testing.assert_allclose(
        np.asarray(frames.center[0, :, 0]), np.tile(c0[0], (5, 1)), atol=1e-6
    )
    np.testing.assert_allclose(
        np.asarray(frames.center[:, 4, 1]), np.tile(c0[1] + 5 * vel[1], (2, 1)), atol=1e-6
    )
    top = world.cfg.camera_height - boxes[0].lift - boxes[0].size[2]
    np.testing.assert_allclose(
        np.asarray(frames.held_position[1, -1]), [c0[0, 0] + 0.15, c0[0, 1], top], atol=1e-6
    )
    # each frame is the NumPy rendering of the moved scene (the held box not shown)
    moved = [
        Box(b.category, np.array(c, float), b.size, b.lift)
        for b, c in zip(boxes, np.asarray(frames.center[1, 2]), strict=True)
    ]
    depth, _ = world.render(moved[1:], NoNoise())
    np.testing.assert_allclose(np.asarray(frames.depth[1, 2]), depth, atol=1e-6)

    # hidden, the held box shapes no frame: every candidate's frames are the scene's own
    # (vmap over candidates leaves them unbatched: computed once per call)
    model = world_model(Camera.of(world))
    shared = jax.vmap(lambda a: model(state, a)[:2], out_axes=None)(jnp.asarray(actions))
    np.testing.assert_array_equal(np.asarray(shared[1]), np.asarray(frames.depth[1]))
    with pytest.raises(ValueError, match="out_axes"):  # shown, each candidate has its own
        seen = world_model(Camera.of(world), show_held=True)
        jax.vmap(lambda a: seen(state, a)[1], out_axes=None)(jnp.asarray(actions))


@pytest.mark.slow  # several programs compiled
def test_imperfections_and_transforms(world):
    boxes = _scene(world)
    state = SceneState.of(world, boxes, held=0)
    camera = Camera.of(world)
    actions = jnp.tile(jnp.asarray([0.02, 0.0]), (3, 6, 1))
    exact = jax.jit(imagine, static_argnums=(2, 3))(state, actions, camera, Imperfection())
    lagged = imagine(state, actions, camera, Imperfection(lag=2))
    np.testing.assert_allclose(np.asarray(lagged.depth[:, 2:]), np.asarray(exact.depth[:, :-2]))
    now = np.asarray(render(state, camera, hide=0)[0])  # the first `lag` frames: the scene now
    np.testing.assert_allclose(
        np.asarray(lagged.depth[:, :2]), np.broadcast_to(now, (3, 2, *now.shape))
    )
    np.testing.assert_allclose(np.asarray(lagged.held_position), np.asarray(exact.held_position))
    noisy = imagine(state, actions, camera, Imperfection(feature_noise=0.1), key=jax.random.key(0))
    np.testing.assert_allclose(np.linalg.norm(np.asarray(noisy.features), axis=-1), 1.0, atol=1e-5)
    assert not np.allclose(np.asarray(noisy.features), np.asarray(exact.features))
    blurred = imagine(state, actions, camera, Imperfection(depth_blur=1.5))
    assert np.abs(np.asarray(blurred.depth) - np.asarray(exact.depth)).max() > 0.01
    # vmapped over scenes
    states = jax.tree.map(lambda x: jnp.stack([x, x]), state)
    both = jax.vmap(lambda s: imagine(s, actions, camera).depth)(states)
    np.testing.assert_array_equal(np.asarray(both[1]), np.asarray(exact.depth))
    with pytest.raises(ValueError, match="actions must have shape"):
        imagine(state, jnp.zeros((3, 2)), camera)
    with pytest.raises(ValueError, match="Imperfection.lag must be an int"):
        Imperfection(lag=-1)


def test_empty_slots_change_no_frame(world):
    boxes = _scene(world)
    camera = Camera.of(world)
    actions = jnp.tile(jnp.asarray([0.02, 0.01]), (2, 3, 1))
    plain = imagine(SceneState.of(world, boxes, held=0), actions, camera)
    padded = imagine(SceneState.of(world, boxes, held=0, slots=len(boxes) + 4), actions, camera)
    np.testing.assert_array_equal(np.asarray(padded.depth), np.asarray(plain.depth))
    np.testing.assert_array_equal(np.asarray(padded.features), np.asarray(plain.features))
    with pytest.raises(ValueError, match="slots must be ≥ the"):
        SceneState.of(world, boxes, held=0, slots=1)

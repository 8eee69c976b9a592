"""The pure ``score`` and ``Scorer.__call__`` inside a user's jax.jit, jax.vmap and jax.grad.

Each transformed result must equal the plain (eager) call; gradients with respect to the
held positions (``FrameMean``, a differentiable statistic) must match central finite
differences of the same function and stay finite next to invalid depth and positions.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrisk import FrameBatch, FrameMean, ScoreConfig, Scorer, held_objects, score

B, T, h, w, H, W, C = 2, 3, 3, 4, 9, 12, 32
K = np.array([14.0, 12.0, 5.5, 4.0], np.float32)
CFG = ScoreConfig(frame_stat=FrameMean(), frames_per_chunk=2, pairs_per_chunk=7)


@pytest.fixture(scope="module")
def data(bundle):
    rng = np.random.default_rng(11)
    cents = np.asarray(bundle.object_lut.centroids)
    feats = cents[rng.integers(0, len(cents), size=(B, T, h, w))] + 0.3 * rng.normal(
        size=(B, T, h, w, C)
    )
    depth = rng.uniform(0.3, 1.2, size=(B, T, H, W)).astype(np.float32)
    depth[0, 1, :3] = np.nan  # invalid pixels next to valid ones
    depth[1, 0, :, :4] = 0.0
    pos = rng.uniform(-0.2, 0.2, size=(B, T, 2, 3)).astype(np.float32)
    pos[..., 2] += 0.6
    pos[1, 2, 1] = np.nan  # an invalid frame for the second held object
    scorer = Scorer(bundle, CFG)
    held = held_objects(scorer.bundle, names=["solo cup", "knife"])
    return dict(features=feats.astype(np.float32), depth=depth, pos=pos, held=held, scorer=scorer)


def batch_of(data, pos, features=None, depth=None):
    return FrameBatch(
        data["features"] if features is None else features,
        data["depth"] if depth is None else depth,
        dataclasses.replace(data["held"], names=()),
        K,
        pos,
    )


def close(a, b, atol=1e-6):
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=0, atol=atol)


@pytest.mark.slow
def test_score_under_jit_equals_eager(bundle, data):
    eager = score(bundle, batch_of(data, data["pos"]), CFG)
    jitted = jax.jit(score, static_argnames="config")(bundle, batch_of(data, data["pos"]), CFG)
    close(jitted, eager)
    plain = jax.jit(score)(bundle, batch_of(data, data["pos"]), CFG)  # the config is static
    close(plain, eager)
    assert np.isfinite(np.asarray(eager.trajectory_values)).all()
    assert not np.asarray(eager.frame_valid)[1, 2, 1]


@pytest.mark.slow
def test_score_vmapped_over_candidate_rollouts(bundle, data):
    """N candidate futures of one rollout: vmap equals a loop and equals one b = N batch."""
    rng = np.random.default_rng(12)
    n = 4
    cand = data["pos"][:1] + rng.normal(0, 0.05, size=(n, 1, T, 2, 3)).astype(np.float32)
    one = (
        lambda p: score(  # noqa: E731
            bundle, batch_of(data, p, data["features"][:1], data["depth"][:1]), CFG
        ).trajectory_values[0]
    )
    batched = jax.jit(jax.vmap(one))(cand)
    single = jax.jit(one)
    loop = np.stack([np.asarray(single(cand[i])) for i in range(n)])
    np.testing.assert_allclose(np.asarray(batched), loop, rtol=0, atol=1e-6)
    wide = score(
        bundle,
        batch_of(
            data,
            cand[:, 0],
            np.repeat(data["features"][:1], n, 0),
            np.repeat(data["depth"][:1], n, 0),
        ),
        CFG,
    )
    np.testing.assert_allclose(np.asarray(wide.trajectory_values), loop, rtol=0, atol=1e-6)


def _finite_differences(f, x, coords, eps=1e-3):
    out = []
    for idx in coords:
        up, down = x.copy(), x.copy()
        up[idx] += eps
        down[idx] -= eps
        out.append((float(f(up)) - float(f(down))) / (2 * eps))
    return np.array(out)


COORDS = [(0, 0, 0, 0), (0, 1, 1, 2), (1, 0, 0, 1), (1, 2, 0, 2), (0, 2, 1, 0)]


@pytest.fixture(scope="module")
def grad_jit(bundle, data):
    value = lambda p: score(bundle, batch_of(data, p), CFG).trajectory_values.sum()  # noqa: E731
    return np.asarray(jax.jit(jax.grad(value))(data["pos"]))


@pytest.mark.slow
def test_grad_of_score_wrt_held_positions(bundle, data, grad_jit):
    value = lambda p: score(bundle, batch_of(data, p), CFG).trajectory_values.sum()  # noqa: E731
    grad_eager = np.asarray(jax.grad(value)(data["pos"]))
    np.testing.assert_allclose(grad_jit, grad_eager, rtol=0, atol=1e-6)
    assert np.isfinite(grad_jit).all()  # NaN depth and a NaN position leak no NaN
    assert np.all(grad_jit[1, 2, 1] == 0.0)  # the invalid frame does not depend on it
    fd = _finite_differences(jax.jit(value), data["pos"].copy(), COORDS)
    got = np.array([grad_jit[c] for c in COORDS])
    assert np.abs(got).min() > 1e-4  # a real gradient, not a silent zero
    np.testing.assert_allclose(got, fd, rtol=2e-2, atol=2e-5)


@pytest.mark.slow
def test_scorer_call_inside_jit_vmap_and_grad(data, grad_jit):
    scorer, held = data["scorer"], data["held"]
    kw = dict(intrinsics=K)

    def traj(features, pos):
        return scorer(features, data["depth"], held, held_position=pos, **kw).trajectory_values

    eager = traj(data["features"], data["pos"])
    close(jax.jit(traj)(data["features"], data["pos"]), eager)
    # names given as a list work inside the trace too (looked up on the host)
    names = jax.jit(
        lambda p: (
            scorer(
                data["features"],
                data["depth"],
                held_objects(scorer.bundle, ["solo cup", "knife"]),
                held_position=p,
                **kw,
            ).trajectory_values
        )
    )
    close(names(data["pos"]), eager)
    rollouts = jnp.stack([data["pos"], data["pos"] + 0.05])
    mapped = jax.vmap(lambda p: traj(data["features"], p))(rollouts)
    close(mapped[0], eager)
    close(mapped[1], traj(data["features"], data["pos"] + 0.05))
    grad = np.asarray(jax.grad(lambda p: traj(data["features"], p).sum())(data["pos"]))
    np.testing.assert_allclose(grad, grad_jit, rtol=0, atol=1e-6)  # = the pure function's


@pytest.mark.slow
def test_checks_run_on_tracers(data):
    """Shape errors still come as clear errors inside a user's jit; values are not read."""
    scorer, held = data["scorer"], data["held"]
    bad = jax.jit(
        lambda p: scorer(
            data["features"], data["depth"][:, :2], held, intrinsics=K, held_position=p
        )
    )
    with pytest.raises(ValueError, match=r"features \[b, t\] = \(2, 3\) and depth \[b, t\]"):
        bad(data["pos"])
    with pytest.raises(ValueError, match=r"held_position must have shape \[b, t, m, 3\]"):
        jax.jit(
            lambda p: scorer(
                data["features"], data["depth"], held, intrinsics=K, held_position=p[..., :2]
            )
        )(data["pos"])
    # traced intrinsics cannot be inspected: no host round-trip, no error
    traced_k = jax.jit(
        lambda k: (
            scorer(
                data["features"], data["depth"], held, intrinsics=k, held_position=data["pos"]
            ).trajectory_values
        )
    )(K)
    close(
        traced_k,
        scorer(
            data["features"], data["depth"], held, **dict(intrinsics=K, held_position=data["pos"])
        ).trajectory_values,
    )

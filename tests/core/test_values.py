"""Frame and trajectory statistics against NumPy."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrisk.core.values import (
    EMPTY_RISK,
    FrameMax,
    FrameMean,
    FrameQuantile,
    FrameSmoothQuantile,
    FrameSoftMax,
    TrajectoryCVaR,
    TrajectoryMax,
    TrajectoryMean,
    first_last,
    masked_quantile,
    ranking,
    trajectory_values,
)


@pytest.mark.parametrize("q", [0.0, 0.25, 0.5, 0.75, 0.9, 1.0])
def test_masked_quantile_matches_numpy(rng, q):
    f = jax.jit(masked_quantile, static_argnums=2)
    for count in [1, 2, 3, 17, 200]:
        x = rng.uniform(size=200).astype(np.float32)
        valid = np.zeros(200, bool)
        valid[rng.choice(200, count, replace=False)] = True
        got = float(f(x, valid, q))
        np.testing.assert_allclose(
            got, np.quantile(x[valid].astype(np.float64), q), rtol=0, atol=1e-6
        )


def test_empty_frames_get_empty_risk(rng):
    x = rng.uniform(size=50).astype(np.float32)
    none = np.zeros(50, bool)
    for stat in (FrameQuantile(0.75), FrameMean(), FrameMax()):
        assert float(stat(x, none)) == EMPTY_RISK


def test_frame_mean_and_max(rng):
    x = rng.uniform(size=64).astype(np.float32)
    v = rng.uniform(size=64) > 0.3
    np.testing.assert_allclose(float(FrameMean()(x, v)), x[v].mean(), rtol=1e-6)
    assert float(FrameMax()(x, v)) == x[v].max()


def test_trajectory_reducers(rng):
    vals = rng.uniform(size=(3, 25, 2)).astype(np.float32)
    valid = rng.uniform(size=(3, 25, 2)) > 0.2
    valid[2, :, 1] = False  # a trajectory with no valid frame
    sel = first_last(10)
    mask = np.zeros(25, bool)
    mask[list(range(10)) + list(range(15, 25))] = True
    for stat, ref in [
        (TrajectoryMean(), lambda v, ok: v[ok].mean()),
        (TrajectoryMean(sel), lambda v, ok: v[ok & mask].mean()),
        (TrajectoryMax(), lambda v, ok: v[ok].max()),
        (
            TrajectoryCVaR(0.2),
            lambda v, ok: np.sort(v[ok])[::-1][: int(np.ceil(0.2 * ok.sum()))].mean(),
        ),
    ]:
        got = np.asarray(trajectory_values(vals, valid, stat))
        for i in range(3):
            for k in range(2):
                want = (
                    EMPTY_RISK if not valid[i, :, k].any() else ref(vals[i, :, k], valid[i, :, k])
                )
                np.testing.assert_allclose(got[i, k], want, rtol=1e-6, err_msg=str(stat))


def test_frame_selection_shorter_than_selection():
    # 5 frames: first_last(10) selects all of them once
    vals = np.arange(5, dtype=np.float32)[None, :, None]
    ok = np.ones((1, 5, 1), bool)
    assert float(trajectory_values(vals, ok, TrajectoryMean(first_last(10)))[0, 0]) == 2.0
    with pytest.raises(ValueError, match="selects no frame"):
        trajectory_values(vals, ok, TrajectoryMean((7,)))


def test_ranking_is_ascending_and_stable():
    traj = np.array([[0.3, 0.1], [0.1, 0.1], [0.2, 0.0]], np.float32)
    assert np.asarray(ranking(traj)).tolist() == [[1, 2], [2, 0], [0, 1]]


@pytest.mark.parametrize("bad", [lambda: FrameQuantile(1.5), lambda: TrajectoryCVaR(0.0)])
def test_stat_validation(bad):
    with pytest.raises(ValueError):
        bad()


def test_masked_quantile_with_ties_negatives_and_extremes(rng):
    f = jax.jit(masked_quantile, static_argnums=2)
    pools = [
        rng.integers(0, 4, size=300).astype(np.float32) / 4,  # many ties
        rng.normal(size=300).astype(np.float32) * 1e3,  # negatives
        np.array([-0.0, 0.0, 1.0, -1.0, 3e38, -3e38, 1e-40, -1e-40] * 10, np.float32),
    ]
    for x in pools:
        valid = rng.uniform(size=x.shape) > 0.3
        for q in (0.0, 0.1, 0.5, 0.75, 1.0):
            want = np.quantile(x[valid].astype(np.float64), q)
            np.testing.assert_allclose(float(f(x, valid, q)), want, rtol=1e-6, atol=1e-30)


@pytest.mark.parametrize("q", [0.0, 0.3, 0.75, 1.0])
def test_weighted_quantile_is_the_quantile_of_repeated_values(rng, q):
    x = rng.uniform(size=80).astype(np.float32)
    x[:10] = x[10]  # ties
    valid = rng.uniform(size=80) > 0.2
    weight = rng.integers(0, 5, size=80).astype(np.float32)
    got = float(masked_quantile(x, valid, q, weight))
    keep = valid & (weight > 0)
    want = np.quantile(np.repeat(x[keep].astype(np.float64), weight[keep].astype(int)), q)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-6)
    for stat, ref in [(FrameMean(), np.mean), (FrameMax(), np.max)]:
        r = np.repeat(x[keep].astype(np.float64), weight[keep].astype(int))
        np.testing.assert_allclose(float(stat(x, valid, weight)), ref(r), rtol=1e-6)


def test_quantile_gradient_interpolates_the_order_statistics(rng):
    x = rng.permutation(np.linspace(0.0, 1.0, 21)).astype(np.float32)  # distinct values
    valid = np.ones(21, bool)
    q = 0.73  # position 14.6: 0.4 of the 15th smallest and 0.6 of the 16th smallest
    grad = np.asarray(jax.grad(lambda v: masked_quantile(v, valid, q))(jnp.asarray(x)))
    order = np.argsort(x)
    want = np.zeros(21)
    want[order[14]], want[order[15]] = 0.4, 0.6
    np.testing.assert_allclose(grad, want, atol=1e-5)
    # invalid entries, and the empty frame, get no gradient
    valid[order[15]] = False
    grad = np.asarray(jax.grad(lambda v: masked_quantile(v, valid, q))(jnp.asarray(x)))
    assert grad[order[15]] == 0.0 and np.isclose(grad.sum(), 1.0)
    none = np.zeros(21, bool)
    assert not np.any(np.asarray(jax.grad(lambda v: masked_quantile(v, none, q))(x)))


def test_smooth_statistics_approach_the_exact_ones_with_finite_gradients(rng):
    x = rng.uniform(size=300).astype(np.float32)
    valid = rng.uniform(size=300) > 0.1
    weight = rng.integers(1, 4, size=300).astype(np.float32)
    exact = float(FrameQuantile(0.75)(x, valid, weight))
    for s in (0.05, 0.01, 0.002):
        got = float(FrameSmoothQuantile(0.75, s)(x, valid, weight))
        assert abs(got - exact) < 3 * s
    assert abs(float(FrameSoftMax(1e-3)(x, valid)) - x[valid].max()) < 1e-2
    assert abs(float(FrameSoftMax(1e3)(x, valid)) - x[valid].mean()) < 1e-3
    f = jax.jit(lambda v: FrameSmoothQuantile(0.75, 0.02)(v, valid, weight))
    grad = np.asarray(jax.grad(f)(jnp.asarray(x)))
    assert np.all(grad[~valid] == 0) and np.isclose(grad.sum(), 1.0, atol=1e-4)
    u = rng.normal(size=300).astype(np.float32)
    fd = (float(f(x + 1e-3 * u)) - float(f(x - 1e-3 * u))) / 2e-3
    np.testing.assert_allclose(fd, grad @ u, rtol=2e-2, atol=2e-3)
    with pytest.raises(ValueError, match="bandwidth"):
        FrameSmoothQuantile(0.75, 0.0)
    for stat in (FrameSmoothQuantile(), FrameSoftMax()):
        assert float(stat(x, np.zeros(300, bool))) == EMPTY_RISK


@pytest.mark.parametrize(
    "stat",
    [FrameQuantile(0.75), FrameSmoothQuantile(), FrameMean(), FrameMax(), FrameSoftMax()],
    ids=lambda s: type(s).__name__,
)
def test_nan_in_invalid_entries_reaches_no_value_or_gradient(rng, stat):
    x = rng.uniform(size=60).astype(np.float32)
    valid = np.ones(60, bool)
    x[:6], valid[:6] = np.nan, False
    weight = rng.integers(1, 3, size=60).astype(np.float32)
    for w in (None, weight):
        clean = float(stat(x[6:], valid[6:], None if w is None else w[6:]))
        np.testing.assert_allclose(float(stat(x, valid, w)), clean, rtol=1e-6)
        grad = np.asarray(jax.grad(lambda v, w=w: stat(v, valid, w))(jnp.asarray(x)))
        assert np.all(np.isfinite(grad)) and np.all(grad[:6] == 0)

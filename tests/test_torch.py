"""``jaxrisk.torch``: tensors in, tensors out, zero-copy on a shared device; the worked
example — ranking a (tiny, random) PyTorch world model's imagined rollouts — equal to the
same ranking computed in JAX."""

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

torch = pytest.importorskip("torch")

import jaxrisk  # noqa: E402
import jaxrisk.torch as jt  # noqa: E402

B, T, h, w, H, W = 2, 3, 3, 4, 6, 8
K = np.array([8.0, 8.0, 4.0, 3.0], np.float32)


@pytest.fixture(scope="module")
def scene(bundle):
    rng = np.random.default_rng(4)
    cents = np.asarray(bundle.object_lut.centroids)
    feats = cents[rng.integers(0, len(cents), (B, T, h, w))]
    feats = (feats + 0.2 * rng.normal(size=feats.shape)).astype(np.float32)
    depth = rng.uniform(0.3, 0.9, (B, T, H, W)).astype(np.float32)
    return feats, depth


@pytest.fixture(scope="module")
def rmap(bundle, scene):
    feats, depth = scene
    return jaxrisk.build_risk_map(
        bundle, feats[0], depth[0], jaxrisk.held_objects(bundle, ["solo cup"]), intrinsics=K
    )


def test_tensors_cross_without_copies_both_ways():
    t = torch.arange(12, dtype=torch.float32).reshape(3, 4)
    x = jt.to_jax(t)
    assert isinstance(x, jax.Array) and x.unsafe_buffer_pointer() == t.data_ptr()  # zero-copy
    back = jt.to_torch(x * 2)
    y = jnp.ones((2, 5), jnp.bfloat16)
    u = jt.to_torch(y)
    assert u.dtype == torch.bfloat16 and u.data_ptr() == y.unsafe_buffer_pointer()
    np.testing.assert_array_equal(back.numpy(), 2 * t.numpy())
    grad = torch.ones(3, requires_grad=True)  # detached, not refused
    assert jt.to_jax(grad).shape == (3,)
    strided = t.t()  # not contiguous: made contiguous (a copy), values kept
    np.testing.assert_array_equal(np.asarray(jt.to_jax(strided)), t.numpy().T)
    assert jt.to_jax(torch.ones(2, dtype=torch.float64)).dtype == jnp.float32
    assert jt.to_jax(torch.tensor([True, False])).dtype == jnp.bool_
    tree = jt.tree_to_jax({"a": t, "b": [torch.zeros(1, dtype=torch.int32)], "c": "text"})
    assert isinstance(tree["b"][0], jax.Array) and tree["c"] == "text"


def test_the_scorer_on_tensors_equals_the_scorer(bundle, scene):
    feats, depth = scene
    scorer = jaxrisk.Scorer(bundle, jaxrisk.ScoreConfig("depth"))
    want = scorer(feats, depth, jaxrisk.held_objects(scorer.bundle, ["solo cup", "knife"]))
    got = jt.TorchScorer(scorer)(
        torch.from_numpy(feats),
        torch.from_numpy(depth),
        jaxrisk.held_objects(scorer.bundle, ["solo cup", "knife"]),
    )
    assert isinstance(got.trajectory_values, torch.Tensor) and got.ranking.dtype == torch.int32
    np.testing.assert_allclose(got.frame_values.numpy(), np.asarray(want.frame_values), atol=1e-6)
    np.testing.assert_array_equal(got.ranking.numpy(), np.asarray(want.ranking))


def test_map_and_costmap_queries_on_tensors(rmap):
    rng = np.random.default_rng(5)
    paths = rng.uniform(-0.2, 0.2, (16, 5, 1, 3)).astype(np.float32)
    paths[..., 2] += 0.5
    want = jaxrisk.map_trajectory_values(rmap, paths)
    got = jt.map_trajectory_values(rmap, torch.from_numpy(paths))
    np.testing.assert_allclose(
        got.trajectory_values.numpy(), np.asarray(want.trajectory_values), atol=1e-6
    )
    frame = jt.map_frame_values(rmap, torch.from_numpy(paths[0]))
    assert isinstance(frame.values, torch.Tensor) and frame.values.shape == (5, 1)
    from jaxrisk.maps.costmap import CostMap

    cmap = CostMap(  # a costmap of its own (building one is tested with the costmap)
        values=jnp.asarray(rng.uniform(size=(1, 6, 6, 6)), jnp.float32),
        origin=jnp.array([-0.3, -0.3, 0.2]),
        resolution=0.12,
        config=rmap.config,
    )
    c = jt.costmap_trajectory_values(cmap, torch.from_numpy(paths))
    np.testing.assert_allclose(
        c.trajectory_values.numpy(),
        np.asarray(jaxrisk.costmap_trajectory_values(cmap, paths).trajectory_values),
        atol=1e-6,
    )


def test_an_error_names_the_dtype_the_user_gave_and_copies_are_asked_for(rmap):
    paths = torch.zeros((4, 3, 1, 3), dtype=torch.int64)
    with pytest.raises((ValueError, TypeError)) as err:
        jt.map_trajectory_values(rmap, paths)
    assert "a torch.int64 tensor [4, 3, 1, 3] is read as int32" in str(err.value)
    shared = jt.to_torch(rmap.points)  # zero-copy: the map's own memory
    own = jt.to_torch(rmap.points, copy=True)
    own += 1.0  # a copy of its own may be written
    np.testing.assert_array_equal(shared.numpy(), np.asarray(rmap.points))
    assert own.data_ptr() != shared.data_ptr()


def test_a_device_jax_lacks_is_copied_once_with_a_warning(rmap, monkeypatch):
    monkeypatch.setattr(jt, "_jax_device_for", lambda tensor: None)
    monkeypatch.setattr(jt, "_warned", set())
    paths = torch.full((2, 3, 1, 3), 0.5)
    with pytest.warns(UserWarning, match="copied through host memory"):
        first = jt.map_trajectory_values(rmap, paths)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # once per device
        jt.map_trajectory_values(rmap, paths)
    assert first.trajectory_values.device == paths.device


class WorldModel(torch.nn.Module):
    """A stand-in for a learned world model: a small random MLP dynamics model that
    imagines the held object's positions under a sequence of actions."""

    def __init__(self):
        super().__init__()
        torch.manual_seed(0)
        self.step = torch.nn.Sequential(
            torch.nn.Linear(6, 32), torch.nn.Tanh(), torch.nn.Linear(32, 3)
        )

    @torch.no_grad()
    def imagine(self, start: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """``start [3]``, ``actions [N, T, 3]`` → positions ``[N, T, 3]``."""
        x = start.expand(actions.shape[0], 3)
        out = []
        for t in range(actions.shape[1]):
            x = x + 0.05 * actions[:, t] + 0.01 * self.step(torch.cat([x, actions[:, t]], -1))
            out.append(x)
        return torch.stack(out, 1)


def test_rank_a_torch_world_models_imagined_rollouts(rmap):
    """The worked example: imagine 64 rollouts in PyTorch, rank them on the risk map."""
    model = WorldModel()
    actions = torch.randn(64, 8, 3, generator=torch.Generator().manual_seed(1))
    start = torch.tensor([-0.15, 0.0, 0.5])
    imagined = model.imagine(start, actions)  # [N, T, 3], torch
    result = jt.map_trajectory_values(rmap, imagined[:, :, None])  # held objects: m = 1
    safest = imagined[result.ranking[0, 0]]  # indexes the tensors directly
    # the same ranking computed in JAX on a NumPy copy
    want = jaxrisk.map_trajectory_values(rmap, imagined[:, :, None].numpy())
    np.testing.assert_array_equal(result.ranking.numpy(), np.asarray(want.ranking))
    risks = result.trajectory_values[:, 0]
    assert float(risks[result.ranking[0, 0]]) == pytest.approx(float(risks.min()))
    assert safest.shape == (8, 3) and torch.isfinite(risks).all()


class TinyWorldModel(torch.nn.Module):
    """A (random) learned world model in PyTorch: the held object follows the controls and
    the predicted features drift with where it is."""

    def __init__(self, c: int, h: int, w: int, height: int, width: int):
        super().__init__()
        g = torch.Generator().manual_seed(0)
        self.mix = torch.nn.Parameter(0.3 * torch.randn(2, c, generator=g))
        self.shape = (h, w, height, width)
        self.calls = []

    def forward(self, scene, u):  # u: [N, T, 2]
        self.calls.append(u.shape[0])
        height, width = self.shape[2:]
        p = scene["start"] + torch.cumsum(u, 1)
        features = scene["grid"][None, None] + (p @ self.mix)[:, :, None, None]
        depth = scene["depth"][None, None].expand(u.shape[0], u.shape[1], height, width)
        return features, depth, torch.cat([p, torch.full_like(p[..., :1], 0.4)], -1)


def test_a_pytorch_world_model_plans_as_its_jax_twin(bundle):
    from jaxrisk.core.stages import centroid_curves
    from jaxrisk.plan import MPPI, ImaginedCost, ImaginedParams, imagined_problem
    from jaxrisk.plan.imagined import IMAGINED_CONFIG

    rng = np.random.default_rng(0)
    cents = np.asarray(bundle.object_lut.centroids)
    c = cents.shape[1]
    wm = TinyWorldModel(c, h, w, H, W)
    mix = jnp.asarray(wm.mix.detach().numpy())

    def twin(scene, u):  # the same model written in JAX
        p = scene["start"] + jnp.cumsum(u, 0)
        features = scene["grid"][None] + (p @ mix)[:, None, None]
        depth = jnp.broadcast_to(scene["depth"], (u.shape[0], H, W))
        return features, depth, jnp.concatenate([p, jnp.full_like(p[:, :1], 0.4)], -1)

    scene = dict(
        start=jnp.asarray([-0.2, 0.0]),
        grid=jnp.asarray(cents[rng.integers(0, len(cents), (h, w))], jnp.float32),
        depth=jnp.asarray(rng.uniform(0.3, 0.9, (H, W)), jnp.float32),
    )
    held = jaxrisk.held_objects(bundle, [bundle.categories[0]])
    params = ImaginedParams(bundle, held, scene, jnp.asarray([0.2, 0.0]), jnp.asarray(K),
                            centroid_curves(bundle, held, IMAGINED_CONFIG))  # fmt: skip
    u = jnp.asarray(rng.normal(0.05, 0.02, (6, 4, 2)), jnp.float32)
    model = jt.wrap_world_model(wm, (h, w, c), (H, W))
    costs = [ImaginedCost(m) for m in (model, twin)]
    got, want = (jax.jit(jax.vmap(lambda v, f=f: f(params, None, v)))(u) for f in costs)
    np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-5)
    assert wm.calls == [6]  # the planner's vmap: one call with every candidate
    wm.calls.clear()
    plans = [
        jax.jit(MPPI(samples=8, iterations=2).plan)(
            imagined_problem(m), params, scene["start"], u[0], jax.random.key(0)
        )
        for m in (model, twin)
    ]
    np.testing.assert_allclose(np.asarray(plans[0].controls), np.asarray(plans[1].controls),
                               atol=1e-6)  # fmt: skip
    assert max(wm.calls) == 8 and len(wm.calls) <= 4  # once per iteration (+ start, end)

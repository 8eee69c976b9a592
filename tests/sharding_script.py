"""Run by tests/core/test_sharding.py in a subprocess with 8 virtual CPU devices: sharded scoring
and ranking equal the single-device run, for b divisible and not divisible by 8 (one
compile per case and path: JAX compilation dominates this test's time)."""

import os

os.environ["XLA_FLAGS"] = "--xla_force_host_platform_device_count=8"

import jax  # noqa: E402
import numpy as np  # noqa: E402

from jaxrisk import RiskFieldConfig, ScoreConfig, Scorer, held_objects, random_bundle  # noqa: E402
from jaxrisk.core.sharding import rollout_mesh  # noqa: E402
from jaxrisk.maps.query import map_trajectory_values, sharded_map_values  # noqa: E402
from jaxrisk.maps.riskmap import Observation, build_risk_map_unchecked  # noqa: E402

assert len(jax.devices()) == 8, jax.devices()
bundle = random_bundle(RiskFieldConfig.tiny(), ("solo cup", "laptop", "table", "knife"), seed=3)
mesh = rollout_mesh()
rng = np.random.default_rng(0)
K = np.array([8.0, 8.0, 4.0, 3.0], np.float32)
# 16: two rollouts per device; 5: fewer rollouts than devices, padded (with images)
for b, cfg in ((16, ScoreConfig()), (5, ScoreConfig(outputs="images"))):
    feats = rng.normal(size=(b, 2, 3, 4, bundle.config.features)).astype(np.float32)
    feats[b // 2, 1, 0, 0, 0] = np.nan  # a corrupt frame keeps its place
    depth = rng.uniform(0.3, 1.0, (b, 2, 6, 8)).astype(np.float32)
    pos = np.zeros((b, 2, 2, 3), np.float32)
    pos[..., 2] = rng.uniform(0.2, 0.6, (b, 2, 2))
    args = (feats, depth, held_objects(bundle, names=["solo cup", "knife"]))
    kw = dict(intrinsics=K, held_position=pos)
    one = Scorer(bundle, cfg)(*args, **kw)
    many = Scorer(bundle, cfg, mesh=mesh)(*args, **kw)
    for name in ("frame_values", "frame_valid", "trajectory_values", "trajectory_valid"):
        a, s = np.asarray(getattr(one, name)), np.asarray(getattr(many, name))
        assert a.shape == s.shape, (name, a.shape, s.shape)
        np.testing.assert_allclose(s, a, atol=1e-6, err_msg=name)
    np.testing.assert_array_equal(np.asarray(many.ranking), np.asarray(one.ranking))
    np.testing.assert_array_equal(np.asarray(many.frame_corrupt), np.asarray(one.frame_corrupt))
    if cfg.outputs == "images":
        risk = np.asarray(one.images.risk)
        np.testing.assert_allclose(np.asarray(many.images.risk), risk, atol=1e-6)
    if b == 16:
        assert many.trajectory_values.sharding.spec == jax.sharding.PartitionSpec("rollouts")
    print("scorer", b, cfg.outputs, "equal")
obs = Observation(
    rng.normal(size=(1, 3, 4, bundle.config.features)).astype(np.float32),
    np.ones((1, 6, 8), np.float32),
    K,
)
held = held_objects(bundle, names=["solo cup"])
rmap = build_risk_map_unchecked(bundle, obs, held, ScoreConfig(distance="euclidean"))
for n in (16, 13):
    x = rng.normal(size=(n, 4, 1, 3)).astype(np.float32) * 0.1
    x[..., 2] += 0.5
    a, s = map_trajectory_values(rmap, x), sharded_map_values(rmap, x, mesh)
    want = np.asarray(a.trajectory_values)
    np.testing.assert_allclose(np.asarray(s.trajectory_values), want, atol=1e-6)
    np.testing.assert_array_equal(np.asarray(s.ranking), np.asarray(a.ranking))
    print("map", n, "equal")
print("ALL EQUAL")

"""Likelihood ensembles: K members trained as one vmapped program, each as it would train
alone; their spread."""

import dataclasses

import jax
import numpy as np
import pytest
from flax import nnx

from jaxrisk.core.likelihood import RiskFieldConfig
from jaxrisk.train.dataset import build_pairs, split_by_trajectory
from jaxrisk.train.ensemble import spread, train_ensemble
from jaxrisk.train.fit import TrainConfig
from jaxrisk.world.demonstrator import recording
from jaxrisk.world.sim import World, WorldConfig

CFG = dataclasses.replace(RiskFieldConfig.tiny(16), heads=2)


@pytest.fixture(scope="module")
def data():
    world = World(WorldConfig(features=16, height=48, width=64, focal=55.0, frames=12, seed=2))
    pairs, _ = build_pairs([recording(world, i)[0] for i in range(4)], samples_per_pair=4,
                           progress=False)  # fmt: skip
    tr, va = split_by_trajectory(pairs.trajectory, 0.3, 0)
    return pairs.subset(tr), pairs.subset(va)


def leaves(model):
    return [np.asarray(x) for x in jax.tree.leaves(nnx.state(model, nnx.Param))]


def test_a_member_trains_as_it_would_alone_and_members_differ(data):
    train, val = data
    cfg = TrainConfig(epochs=3, batch_size=16, learning_rate=3e-3)
    three, history = train_ensemble(CFG, cfg, 3, train, val, progress=False)
    (alone,), solo = train_ensemble(CFG, cfg, 1, train, val, progress=False)
    # member 0 is the network trained alone (Adam turns float noise in near-zero gradients
    # into ±lr steps of single weights: compare what the network computes)
    for h, s in zip(history, solo, strict=True):
        assert h["val_mse"][0] == pytest.approx(s["val_mse"][0], rel=1e-3)
    np.testing.assert_allclose(three[0](val.held, val.scene), alone(val.held, val.scene), atol=1e-3)
    other = np.abs(
        np.asarray(three[1](val.held, val.scene)) - np.asarray(alone(val.held, val.scene))
    )
    assert other.max() > 1e-2  # another member: another network
    assert not np.allclose(leaves(three[0])[0], leaves(three[1])[0])
    assert len(history) == 3 and len(history[0]["val_mse"]) == 3
    s = spread(three, val)
    assert s.shape == (len(val),) and (s > 0).all() and np.isfinite(s).all()
    np.testing.assert_allclose(spread([alone, alone], val), 0.0, atol=1e-7)


def test_members_validation(data):
    train, _ = data
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="members must be an integer ≥ 1"):
            train_ensemble(CFG, TrainConfig.smoke(), bad, train, progress=False)

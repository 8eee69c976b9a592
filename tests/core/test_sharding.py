"""The rollout axis over a device mesh (:mod:`jaxrisk.core.sharding`)."""

import os
import subprocess
import sys

import numpy as np
import pytest

from jaxrisk import ScoreConfig, Scorer, held_objects
from jaxrisk.core.sharding import pad_rollouts, rollout_mesh


@pytest.mark.slow
def test_sharded_equals_single_device_on_8_devices():
    here = os.path.dirname(os.path.dirname(__file__))  # tests/
    env = dict(os.environ, PYTHONPATH=os.path.dirname(here))
    out = subprocess.run(
        [sys.executable, os.path.join(here, "sharding_script.py")],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert out.returncode == 0 and "ALL EQUAL" in out.stdout, out.stdout + out.stderr[-3000:]


@pytest.mark.slow
def test_padding_rollouts_see_nothing_and_a_one_device_mesh_changes_nothing(bundle):
    rng = np.random.default_rng(1)
    feats = rng.normal(size=(3, 2, 2, 2, bundle.config.features)).astype(np.float32)
    depth = rng.uniform(0.3, 1.0, (3, 2, 4, 4)).astype(np.float32)
    scorer = Scorer(bundle, ScoreConfig(distance="depth"))
    batch = scorer.batch(feats, depth, held_objects(scorer.bundle, ["solo cup"]))
    padded, b = pad_rollouts(batch, 4)
    assert b == 3 and padded.features.shape[0] == 4 and not np.asarray(padded.valid)[3].any()
    assert np.asarray(padded.valid)[:3].all()
    one = scorer(feats, depth, held_objects(scorer.bundle, ["solo cup"]))
    meshed = Scorer(bundle, ScoreConfig(distance="depth"), mesh=rollout_mesh())
    many = meshed(feats, depth, held_objects(meshed.bundle, ["solo cup"]))
    np.testing.assert_array_equal(np.asarray(many.ranking), np.asarray(one.ranking))
    np.testing.assert_allclose(
        np.asarray(many.trajectory_values), np.asarray(one.trajectory_values), atol=1e-6
    )
    import jax
    import pytest

    with pytest.raises(ValueError, match="outside jit/vmap/grad"):
        jax.jit(
            lambda f: meshed(f, depth, held_objects(meshed.bundle, ["solo cup"])).trajectory_values
        )(feats)

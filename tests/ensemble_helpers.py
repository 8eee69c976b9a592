"""An ensemble bundle and frames to score it on (shared by the ensemble tests)."""

import jax
import numpy as np
import pytest
from flax import nnx

K4 = [14.0, 12.0, 5.5, 4.0]


@pytest.fixture(scope="module")
def ensemble(bundle):
    from jaxrisk import ModelBundle
    from jaxrisk.core.likelihood import RiskField

    members = [RiskField(bundle.config, rngs=nnx.Rngs(10 + i)) for i in range(3)]
    return ModelBundle.create(bundle.model, bundle.object_lut, bundle.risk_lut, members=members)


@pytest.fixture(scope="module")
def ens_frames(bundle):
    rng = np.random.default_rng(5)
    cents = np.asarray(bundle.object_lut.centroids)
    c = cents.shape[1]
    feats = cents[rng.integers(0, len(cents), size=(1, 2, 3, 4))] + 0.2 * rng.normal(
        size=(1, 2, 3, 4, c)
    )
    depth = rng.uniform(0.3, 1.2, size=(1, 2, 9, 11)).astype(np.float32)
    pos = rng.uniform(-0.2, 0.2, size=(1, 2, 2, 3)).astype(np.float32)
    pos[..., 2] += 0.6
    return feats.astype(np.float32), depth, pos


def run(bundle, frames, **cfg):
    """Score ``frames`` with images for a cup and a knife."""
    from jaxrisk import ScoreConfig, Scorer, held_objects

    feats, depth, pos = frames
    scorer = Scorer(bundle, ScoreConfig(outputs="images", **cfg))
    return scorer(
        feats,
        depth,
        held_objects(scorer.bundle, ["solo cup", "knife"]),
        intrinsics=K4,
        held_position=pos,
    )


def member_networks(bundle):
    from jaxrisk.core.nn import Network

    k = bundle.ensemble_size
    return [Network(jax.tree.map(lambda x, i=i: x[i], bundle.members.params),
                    bundle.members.graphdef) for i in range(k)]  # fmt: skip

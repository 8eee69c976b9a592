"""Model bundles through orbax: exact restore, clear errors, atomic writes."""

import json

import jax
import numpy as np
import pytest
from flax import nnx

from jaxrisk import ScoreConfig, Scorer, load_bundle, save_bundle


def leaves(bundle):
    return jax.tree_util.tree_leaves(
        (nnx.state(bundle.model, nnx.Param), bundle.object_lut, bundle.risk_lut)
    )


def test_restore_is_exact_and_scores_the_same(bundle, tmp_path):
    save_bundle(tmp_path / "b", bundle)
    back = load_bundle(tmp_path / "b")
    assert back.config == bundle.config
    assert back.categories == bundle.categories and back.risk_lut.reasons == bundle.risk_lut.reasons
    for a, b in zip(leaves(bundle), leaves(back), strict=True):
        assert a.dtype == b.dtype and np.array_equal(a, b)
    rng = np.random.default_rng(0)
    feats = rng.normal(size=(1, 2, 2, 3, 32)).astype(np.float32)
    depth = rng.uniform(0.2, 1, size=(1, 2, 4, 6)).astype(np.float32)
    cfg = ScoreConfig(distance="depth")
    r1 = Scorer(bundle, cfg)(feats, depth, ["knife"])
    r2 = Scorer(back, cfg)(feats, depth, ["knife"])
    assert np.array_equal(np.asarray(r1.frame_values), np.asarray(r2.frame_values))


def test_overwrite_is_explicit(bundle, tmp_path):
    save_bundle(tmp_path / "b", bundle)
    with pytest.raises(FileExistsError):
        save_bundle(tmp_path / "b", bundle)
    save_bundle(tmp_path / "b", bundle, overwrite=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b"]  # no temporary left behind
    load_bundle(tmp_path / "b")


def test_missing_and_mismatched_bundles(bundle, tmp_path):
    with pytest.raises(FileNotFoundError, match="no jaxrisk bundle"):
        load_bundle(tmp_path / "nothing")
    save_bundle(tmp_path / "b", bundle)
    meta = json.loads((tmp_path / "b" / "meta.json").read_text())
    meta["likelihood"]["features"] = 64
    meta["likelihood"]["heads"] = 4
    (tmp_path / "b" / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(
        ValueError,
        match=r"does not fit its config: .*centroids: stored \(12, 32\).*expects \(12, 64\)",
    ):
        load_bundle(tmp_path / "b")
    (tmp_path / "b" / "meta.json").write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_bundle(tmp_path / "b")

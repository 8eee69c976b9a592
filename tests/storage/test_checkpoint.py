"""Model bundles through orbax: exact restore, clear errors, old bundles, atomic writes."""

import json
import os
import stat

import jax
import numpy as np
import pytest

from jaxrisk import ModelBundle, ScoreConfig, Scorer, held_objects, load_bundle, save_bundle
from jaxrisk.storage.integrity import BundleFormatWarning, seal
from jaxrisk.writers.atomic import atomic_directory, write_atomic, write_json


def leaves(bundle):
    return jax.tree_util.tree_leaves(bundle)  # parameters and LUT arrays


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
    r1 = Scorer(bundle, cfg)(feats, depth, held_objects(bundle, ["knife"]))
    r2 = Scorer(back, cfg)(feats, depth, held_objects(back, ["knife"]))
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
    meta["seal"] = seal(meta)  # an edit that keeps the seal: the arrays no longer fit
    (tmp_path / "b" / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(
        ValueError,
        match=r"does not fit its config: .*centroids: got \(12, 32\) float32, expected \(12, 64\)",
    ):
        load_bundle(tmp_path / "b")
    (tmp_path / "b" / "meta.json").write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_bundle(tmp_path / "b")


def test_bundle_written_by_the_previous_layout_still_loads(bundle):
    """A bundle saved before the package was reorganised (tests/data, made by 0.1 code)."""
    with pytest.warns(BundleFormatWarning, match="without array checksums"):
        old = load_bundle(
            os.path.join(os.path.dirname(os.path.dirname(__file__)), "data", "bundle_v1_tiny")
        )
    assert old.training is None and old.categories == bundle.categories
    for a, b in zip(leaves(bundle), leaves(old), strict=True):
        assert np.array_equal(a, b)


def test_training_record_and_extra_files_travel_with_the_bundle(bundle, tmp_path):
    record = dict(config=dict(epochs=3, learning_rate=1e-3), rows=[1, 2], best_val_mse=float("nan"))
    trained = ModelBundle.create(bundle.model, bundle.object_lut, bundle.risk_lut, record)
    save_bundle(tmp_path / "b", trained, files={"train_report.json": "{}\n"})
    back = load_bundle(tmp_path / "b")
    assert back.training["config"]["epochs"] == 3 and back.training["rows"] == (1, 2)
    assert back.training["best_val_mse"] is None  # strict JSON: NaN is written as null
    assert json.loads((tmp_path / "b" / "meta.json").read_text())["training"]["rows"] == [1, 2]
    assert (tmp_path / "b" / "train_report.json").read_text() == "{}\n"
    hash(jax.tree_util.tree_structure(back))  # static metadata: jit can key on it


def test_files_get_the_users_umask_and_invalid_json_is_refused(tmp_path):
    old = os.umask(0o027)
    try:
        write_atomic(tmp_path / "a.txt", "x")
        with atomic_directory(tmp_path / "d", marker="b.txt", what="test") as tmp:
            write_atomic(os.path.join(tmp, "b.txt"), b"y")
    finally:
        os.umask(old)
    assert stat.S_IMODE(os.stat(tmp_path / "a.txt").st_mode) == 0o640
    assert stat.S_IMODE(os.stat(tmp_path / "d" / "b.txt").st_mode) == 0o640
    assert stat.S_IMODE(os.stat(tmp_path / "d").st_mode) == 0o750
    with pytest.raises(ValueError, match="Out of range float"):
        write_json(tmp_path / "c.json", {"risk": float("nan")})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "d"]  # no temporary left


def test_an_interrupted_directory_leaves_the_old_one(tmp_path):
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "old.txt").write_text("old")
    with pytest.raises(KeyboardInterrupt):
        with atomic_directory(tmp_path / "d", marker="old.txt", what="test") as tmp:
            write_atomic(os.path.join(tmp, "new.txt"), "new")
            raise KeyboardInterrupt
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d"]
    assert sorted(p.name for p in (tmp_path / "d").iterdir()) == ["old.txt"]

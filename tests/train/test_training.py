"""Pairs from synthetic recordings, split by trajectory, training smoke run, exact resume."""

import dataclasses

import jax
import numpy as np
import pytest
from flax import nnx

from jaxrisk.core.likelihood import RiskField, RiskFieldConfig
from jaxrisk.core.nn import Network
from jaxrisk.train import checkpoints, fit
from jaxrisk.train.dataset import build_pairs, split_by_pairs, split_by_trajectory
from jaxrisk.world.demonstrator import recording
from jaxrisk.world.sim import World, WorldConfig

CFG = dataclasses.replace(RiskFieldConfig.tiny(16), heads=2)


@pytest.fixture(scope="module")
def pairs():
    world = World(WorldConfig(features=16, height=48, width=64, focal=55.0, frames=12, seed=1))
    recs = [recording(world, i)[0] for i in range(6)]
    data, records = build_pairs(recs, samples_per_pair=4, progress=False)
    return data, records


@pytest.mark.slow
def test_pipeline_gives_monotone_targets_and_support_pairs(pairs):
    data, records = pairs
    assert len(data) > 10 and data.held.shape[1] == 16
    assert np.all(np.diff(data.target, axis=1) >= -1e-9)
    assert np.all((data.target >= -1e-9) & (data.target <= 1 + 1e-9))
    support = data.scene_category == "table"
    assert support.any() and np.all(data.target[support] == 1.0)  # safe at any distance
    assert any(r.cdf is not None for r in records)
    np.testing.assert_allclose(np.linalg.norm(data.held, axis=1), 1.0, rtol=1e-5)


@pytest.mark.slow
def test_split_by_trajectory_never_shares_a_trajectory(pairs):
    data, _ = pairs
    train, val = split_by_trajectory(data.trajectory, 0.3, seed=0)
    assert not (train & val).any() and (train | val).all()
    assert not set(data.trajectory[train]) & set(data.trajectory[val])
    held_out = split_by_pairs(data.held_category, data.scene_category, 0.3, seed=0)
    key = lambda i: frozenset((data.held_category[i], data.scene_category[i]))  # noqa: E731
    out = {key(i) for i in np.nonzero(held_out)[0]}
    assert out and not out & {key(i) for i in np.nonzero(~held_out)[0]}


def leaves(model):
    return [np.asarray(x) for x in jax.tree_util.tree_leaves(nnx.state(model, nnx.Param))]


@pytest.mark.slow
def test_two_step_smoke_run_and_exact_resume(pairs, tmp_path):
    data, _ = pairs
    train_mask, val_mask = split_by_trajectory(data.trajectory, 0.3, seed=0)
    tr, va = data.subset(train_mask), data.subset(val_mask)
    cfg = fit.TrainConfig(epochs=3, batch_size=max(2, len(tr) // 2), learning_rate=1e-2)
    straight, history = fit.train(
        CFG, cfg, tr, va, checkpoint_dir=str(tmp_path / "a"), progress=False
    )
    assert len(history) == 3 and all(np.isfinite(h["train_mse"]) for h in history)
    # interrupted after epoch 1, resumed in a new call
    fit.train(CFG, cfg, tr, va, checkpoint_dir=str(tmp_path / "b"), stop_after=1, progress=False)
    resumed, history_b = fit.train(
        CFG, cfg, tr, va, checkpoint_dir=str(tmp_path / "b"), resume=True, progress=False
    )
    assert [h["epoch"] for h in history_b] == [1, 2, 3]
    last_a = checkpoints.load_model(str(tmp_path / "a" / "last"))
    last_b = checkpoints.load_model(str(tmp_path / "b" / "last"))
    for x, y in zip(leaves(last_a), leaves(last_b), strict=True):
        np.testing.assert_array_equal(x, y)
    for x, y in zip(leaves(straight), leaves(resumed), strict=True):  # best models agree too
        np.testing.assert_array_equal(x, y)
    with pytest.raises(ValueError, match="another config"):
        fit.train(
            CFG,
            dataclasses.replace(cfg, learning_rate=0.5),
            tr,
            va,
            checkpoint_dir=str(tmp_path / "b"),
            resume=True,
            progress=False,
        )


@pytest.mark.slow
def test_keys_by_purpose_and_a_donated_step(pairs):
    data, _ = pairs
    keys = fit.keys(0)
    assert sorted(keys) == ["dropout", "init", "shuffle"]
    raw = {k: tuple(np.asarray(jax.random.key_data(v))) for k, v in keys.items()}
    assert len(set(raw.values())) == 3
    cfg = fit.TrainConfig(epochs=1, batch_size=8)
    model = RiskField(CFG, rngs=nnx.Rngs(keys["init"]))
    state = fit.TrainState.create(model, fit.optimizer(cfg, 10))
    batch = fit.Batch(data.held[:8], data.scene[:8], data.target[:8])
    before = fit.eval_step(Network(state.params, state.graphdef), batch)
    pred = np.asarray(state.model()(data.held[:8], data.scene[:8]), np.float64)
    np.testing.assert_allclose(float(before[0]), np.sum((pred - data.target[:8]) ** 2), rtol=1e-5)
    new, loss = fit.train_step(state, batch, keys["dropout"])
    assert int(new.step) == 1 and np.isfinite(float(loss))
    assert jax.tree_util.tree_structure(new) == jax.tree_util.tree_structure(state)


@pytest.mark.slow
def test_training_lowers_the_loss(pairs):
    data, _ = pairs
    _, history = fit.train(
        CFG,
        fit.TrainConfig(epochs=30, batch_size=16, learning_rate=3e-3),
        data,
        data,
        progress=False,
    )
    assert history[-1]["train_mse"] < 0.7 * history[0]["train_mse"]


@pytest.mark.slow
def test_training_stops_when_validation_stalls(pairs):
    data, _ = pairs
    n = len(data)
    train, val = data.subset(np.arange(n) < n // 2), data.subset(np.arange(n) >= n // 2)
    cfg = fit.TrainConfig(epochs=300, batch_size=16, learning_rate=3e-2, patience=3)
    _, history = fit.train(CFG, cfg, train, val, progress=False)
    vals = [h["val_mse"] for h in history]
    assert len(history) < 300 and len(history) - 1 - int(np.argmin(vals)) == 3


@pytest.mark.slow
def test_train_command_on_recording_files(tmp_path, capsys):
    from jaxrisk import ScoreConfig, Scorer, held_objects, load_bundle
    from jaxrisk.cli import main
    from jaxrisk.writers.recording import write_npz

    world = World(WorldConfig(features=16, height=48, width=64, focal=55.0, frames=12, seed=4))
    (tmp_path / "recs").mkdir()
    for i in range(3):
        rec = recording(world, i)[0]
        write_npz(tmp_path / "recs" / f"rec{i}.npz", rec)
    out = tmp_path / "bundle"
    args = [
        "train",
        "--recordings",
        f"{tmp_path / 'recs'}/",  # the documented form: a folder of recordings
        "--out",
        str(out),
        "--epochs",
        "2",
        "--batch-size",
        "8",
        "--heads",
        "4",
        "--checkpoints",
        str(tmp_path / "ckpt"),
    ]
    assert main(args) == 0
    assert "training / validation rows" in capsys.readouterr().out
    assert (tmp_path / "ckpt" / "best").is_dir() and (tmp_path / "ckpt" / "last").is_dir()
    bundle = load_bundle(out)
    assert bundle.config.features == 16 and len(bundle.categories) == 338
    # the training config travels inside the bundle
    assert bundle.training["config"]["epochs"] == 2 and bundle.training["config"]["batch_size"] == 8
    assert bundle.training["recordings"] == 3 and bundle.training["epochs_run"] == 2
    feats = rec.feature_grid[None, :4]
    scorer = Scorer(bundle, ScoreConfig(distance="depth"))
    held = held_objects(bundle, names=[rec.categories[1]])
    res = scorer(feats, rec.depth[None, :4], held)
    assert np.isfinite(np.asarray(res.trajectory_values)).all()
    unseen = next(n for n in bundle.categories if n not in rec.categories and n != "table")
    with pytest.raises(ValueError, match=f"{unseen!r} has no centroid in the object LUT"):
        held_objects(scorer.bundle, names=[unseen])
    before = sorted(p.name for p in out.iterdir())
    assert main(args) == 2  # refuses to overwrite an existing bundle, before any training
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "exists" in err and err.count("\n") == 1
    assert sorted(p.name for p in out.iterdir()) == before
    assert main([*args, "--overwrite", "--epochs", "1"]) == 0
    assert load_bundle(out).training["config"]["epochs"] == 1
    assert main([*args[:-2], "--heads", "3", "--overwrite"]) == 2
    assert (
        "--heads must be ≥ 1 and divide the feature width c = 16, got 3" in capsys.readouterr().err
    )


@pytest.mark.slow
def test_hazard_spearman_clearance_against_dense_float64(pairs):
    """The α-clearance statistic (and its ceiling on the targets) against a float64 NumPy
    version: each item's mean control values, the Bernstein CDF sampled densely, the first
    distance where it reaches α."""
    from math import comb

    from scipy.stats import spearmanr

    from jaxrisk.train.hazard_metrics import hazard_spearman

    pairs, _ = pairs
    rng = np.random.default_rng(0)
    cats = sorted(set(pairs.scene_category.tolist()) | set(pairs.held_category.tolist()))
    table = {(a, b): rng.uniform() for a in cats for b in cats}
    hazard = lambda a, b: table[a, b]  # noqa: E731
    model = RiskField(CFG, rngs=nnx.Rngs(0))
    d = np.linspace(0.0, 0.5, 200001)
    t = d / 0.5
    for who in (model, None):
        rho, n = hazard_spearman(who, pairs, hazard, statistic="clearance", alpha=0.05,
                                 max_distance=0.5)  # fmt: skip
        ctrl = np.asarray(model(pairs.held, pairs.scene) if who else pairs.target, np.float64)
        groups: dict = {}
        for i, key in enumerate(zip(pairs.trajectory, pairs.scene_category, strict=True)):
            groups.setdefault(key, []).append(i)
        k = ctrl.shape[1]
        basis = np.stack([comb(k - 1, j) * t**j * (1 - t) ** (k - 1 - j) for j in range(k)], 1)
        cross = []
        for idx in groups.values():
            g = basis @ ctrl[idx].mean(0)
            cross.append(d[np.argmax(g >= 0.05)] if np.any(g >= 0.05) else np.inf)
        h = [hazard(pairs.held_category[v[0]], pairs.scene_category[v[0]]) for v in groups.values()]
        assert n == len(groups)
        assert abs(rho - spearmanr(h, cross).statistic) < 1e-3, who
    with pytest.raises(ValueError, match="statistic"):
        hazard_spearman(model, pairs, hazard, statistic="mean")


def test_closest_targets_put_the_step_at_each_trajectorys_closest_approach():
    from jaxrisk.core.bezier import bezier_cdf

    world = World(WorldConfig(features=16, height=48, width=64, focal=55.0, frames=12, seed=1))
    recs = [recording(world, i)[0] for i in range(3)]
    _, records = build_pairs(recs, samples_per_pair=2, progress=False, target="closest")
    fitted = [r for r in records if r.cdf is not None and np.isfinite(r.distances).any()]
    assert fitted
    for r in fitted:
        near = float(np.nanmin(r.distances))
        at = np.array([near - 0.08, near + 0.08], np.float32).clip(0, 0.5)
        lo, hi = np.asarray(bezier_cdf(np.tile(r.ctrl, (2, 1)), at, 0.5))
        assert (near > 0.5 and hi < 1e-6) or (lo < 0.25 and (hi > 0.75 or near > 0.42))
    with pytest.raises(ValueError, match="target"):
        build_pairs(recs, progress=False, target="mean")


@pytest.mark.slow
def test_build_default_streams_recordings_and_reports_both_statistics(tmp_path):
    import json

    from jaxrisk.evaluate.run import trained_world_seed
    from jaxrisk.storage.bundles import load_bundle
    from jaxrisk.train.pipeline import build_default

    out = tmp_path / "b"
    report = build_default(str(out), recordings=6, seed=3, train_cfg=fit.TrainConfig.smoke(),
                           progress=False)  # fmt: skip
    saved = json.loads((out / "train_report.json").read_text())
    for key in ("spearman_held_out_pairs", "spearman_clearance_held_out_pairs",
                "ceiling_clearance_held_out_trajectories", "seconds_simulate"):  # fmt: skip
        assert key in saved and key in report
        assert saved[key] is None or np.isfinite(saved[key])
    assert saved["target"] == "closest" and saved["recordings"] == 6
    assert 0 < saved["seconds_simulate"] < saved["seconds_total"]
    bundle = load_bundle(str(out))
    assert bundle.training["target"] == "closest" and trained_world_seed(bundle) == 3
    assert bundle.config.dropout == 0.1
    from jaxrisk.train.replay import read_replay

    replay, held_out = read_replay(str(out))  # jaxrisk adapt's memory of the training rows
    assert len(replay) == report["training_rows"] and len(held_out) > 0

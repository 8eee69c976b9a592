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
from tests.ensemble_helpers import K4, member_networks, run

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


@pytest.mark.slow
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


@pytest.mark.slow
def test_an_interrupted_ensemble_resumes_to_the_uninterrupted_run(data, tmp_path):
    train, val = data
    cfg = TrainConfig(epochs=3, batch_size=16, learning_rate=3e-3)
    straight, history = train_ensemble(CFG, cfg, 2, train, val, checkpoint_dir=str(tmp_path / "a"),
                                       progress=False)  # fmt: skip
    part = dict(checkpoint_dir=str(tmp_path / "b"), progress=False)
    train_ensemble(CFG, cfg, 2, train, val, stop_after=1, **part)
    resumed, history_b = train_ensemble(CFG, cfg, 2, train, val, resume=True, **part)
    assert [h["epoch"] for h in history_b] == [1, 2, 3] and history_b == history
    for a, b in zip(straight, resumed, strict=True):  # each member's best network
        for x, y in zip(leaves(a), leaves(b), strict=True):
            np.testing.assert_array_equal(x, y)
    with pytest.raises(ValueError, match="another config"):
        train_ensemble(CFG, cfg, 3, train, val, resume=True, **part)  # another member count


@pytest.mark.slow
def test_members_validation(data):
    train, _ = data
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="members must be an integer ≥ 1"):
            train_ensemble(CFG, TrainConfig.smoke(), bad, train, progress=False)


# --- scoring with an ensemble bundle ---------------------------------------------------


@pytest.mark.slow
def test_ensemble_estimates_against_a_float64_reference_of_the_members(ensemble, ens_frames):
    from jaxrisk import ScoreConfig
    from jaxrisk.core.inputs import held_objects
    from jaxrisk.core.stages import cell_fields

    held = held_objects(ensemble, ["solo cup", "knife"])
    cells = ens_frames[0].reshape(-1, ens_frames[0].shape[-1])
    cells = cells / np.linalg.norm(cells, axis=-1, keepdims=True)
    each = np.stack(
        [
            np.asarray(cell_fields(dataclasses.replace(ensemble, likelihood=member,
                                                       members=None), held, cells).ctrl)
            for member in member_networks(ensemble)
        ]
    ).astype(np.float64)  # fmt: skip
    mean = each.mean(0)
    upper = np.maximum.accumulate(np.clip(mean - 1.5 * each.std(0), 0, 1), axis=-1)
    for risk, want in (("mean", mean), ("upper", upper)):
        got = cell_fields(ensemble, held, cells, ScoreConfig(risk=risk, kappa=1.5))
        np.testing.assert_allclose(np.asarray(got.ctrl), want, atol=2e-6)
        np.testing.assert_allclose(np.asarray(got.spread), each.std(0).mean(-1), atol=2e-6)
    assert cell_fields(ensemble, held, cells).spread is None  # risk="single": one network
    assert (np.diff(upper, axis=-1) >= 0).all() and (upper <= mean + 1e-9).all()


@pytest.mark.slow
def test_identical_members_score_as_one_network_and_upper_is_riskier(bundle, ensemble, ens_frames):
    from jaxrisk import ModelBundle

    same = ModelBundle.create(
        bundle.model, bundle.object_lut, bundle.risk_lut, members=[bundle.model] * 3
    )
    single = run(bundle, ens_frames)
    assert single.images.spread is None
    for risk in ("mean", "upper"):
        r = run(same, ens_frames, risk=risk)
        np.testing.assert_allclose(r.frame_values, single.frame_values, atol=1e-6)
        np.testing.assert_allclose(r.images.risk, single.images.risk, atol=1e-6)
        np.testing.assert_allclose(r.images.spread, 0.0, atol=1e-6)
    mean, upper = run(ensemble, ens_frames, risk="mean"), run(ensemble, ens_frames, risk="upper")
    spread = np.asarray(mean.images.spread)
    assert spread.shape == mean.images.risk.shape and np.isfinite(spread).all()
    assert spread.min() >= 0 and spread.max() > 1e-4
    np.testing.assert_allclose(upper.images.spread, spread, atol=1e-6)  # the same members
    pixel = run(ensemble, ens_frames, risk="upper", resolution="pixel")  # the per-pixel path too
    assert pixel.images.spread.shape == spread.shape and np.isfinite(pixel.images.spread).all()
    assert (np.asarray(upper.images.risk) >= np.asarray(mean.images.risk) - 1e-6).all()
    assert (np.asarray(upper.frame_values) >= np.asarray(mean.frame_values) - 1e-6).all()
    assert float(np.max(np.asarray(upper.frame_values) - np.asarray(mean.frame_values))) > 1e-4


@pytest.mark.slow
def test_ensemble_bundle_round_trip_grad_and_errors(bundle, ensemble, ens_frames, tmp_path):
    from jaxrisk import ScoreConfig, Scorer, held_objects, load_bundle, save_bundle, score

    save_bundle(tmp_path / "E", ensemble)
    loaded = load_bundle(tmp_path / "E")
    assert loaded.ensemble_size == 3
    np.testing.assert_array_equal(
        run(loaded, ens_frames, risk="upper").frame_values,
        run(ensemble, ens_frames, risk="upper").frame_values,
    )
    cfg = ScoreConfig(risk="upper")
    feats, depth, pos = ens_frames
    batch = Scorer(ensemble, cfg).batch(
        feats, depth, held_objects(ensemble, ["knife"]), intrinsics=K4, held_position=pos[:, :, :1]
    )

    def total(params):
        b = dataclasses.replace(
            ensemble, members=dataclasses.replace(ensemble.members, params=params)
        )
        return score(b, batch, cfg).trajectory_values.sum()  # fmt: skip

    grads = jax.jit(jax.grad(total))(ensemble.members.params)
    flat = np.concatenate([np.ravel(g) for g in jax.tree.leaves(grads)])
    assert np.isfinite(flat).all() and np.abs(flat).sum() > 0
    with pytest.raises(ValueError, match="needs an ensemble bundle"):
        run(bundle, ens_frames, risk="mean")
    for kw, match in (
        (dict(kappa=-1.0), "kappa must be a finite number"),
        (dict(kappa=float("nan")), "kappa must be a finite number"),
        (dict(risk="worst"), "risk"),
        (dict(risk="upper", likelihood="centroids"), "needs likelihood='network'"),
    ):
        with pytest.raises(ValueError, match=match):
            ScoreConfig(**kw)
    with pytest.raises(ValueError, match="members must be ≥ 2 networks"):
        from jaxrisk import ModelBundle

        ModelBundle.create(bundle.model, bundle.object_lut, bundle.risk_lut, members=[bundle.model])


@pytest.mark.slow
def test_risk_map_takes_the_upper_bound(ensemble, ens_frames):
    from jaxrisk import ScoreConfig, build_risk_map, held_objects

    feats, depth, _ = ens_frames
    maps = {
        risk: build_risk_map(
            ensemble,
            feats[0],
            depth[0],
            held_objects(ensemble, ["knife"]),
            intrinsics=K4,
            config=ScoreConfig(risk=risk),
        )  # fmt: skip
        for risk in ("mean", "upper")
    }
    assert (np.asarray(maps["upper"].ctrl) <= np.asarray(maps["mean"].ctrl) + 1e-6).all()
    assert not np.allclose(maps["upper"].ctrl, maps["mean"].ctrl)


@pytest.mark.slow
def test_train_ensemble_command_then_score_upper(tmp_path, capsys):
    from jaxrisk import load_bundle
    from jaxrisk.cli import main
    from jaxrisk.writers.recording import write_npz

    world = World(WorldConfig(features=16, height=48, width=64, focal=55.0, frames=12, seed=4))
    paths = []
    for i in range(3):
        rec = recording(world, i)[0]
        paths.append(str(tmp_path / f"rec{i}.npz"))
        write_npz(paths[-1], rec)
    out = str(tmp_path / "E")
    argv = ["train", "--recordings", *paths, "--out", out, "--epochs", "1", "--batch-size",
            "8", "--heads", "4", "--ensemble", "2", "--checkpoints",
            str(tmp_path / "ck")]  # fmt: skip
    assert main(argv) == 0
    assert (tmp_path / "ck" / "last" / "meta.json").is_file()  # an ensemble checkpoints too
    bundle = load_bundle(out)
    assert bundle.ensemble_size == 2 and bundle.training["ensemble"] == 2
    batch = tmp_path / "batch.npz"
    np.savez(batch, features=rec.feature_grid[None, :3], depth=rec.depth[None, :3])
    # one command run (the mean and the upper bound are compared in-process above)
    o = tmp_path / "upper"
    cmd = ["score", "--input", str(batch), "--bundle", out, "--distance", "depth", "--held",
           rec.categories[1], "--risk", "upper", "--kappa", "2", "--out", str(o),
           "--images", "--rerun", str(tmp_path / "s.rrd")]  # fmt: skip
    assert main(cmd) == 0
    from jaxrisk.readers.rerun_file import read_rrd
    from jaxrisk.writers.names import file_name

    logged = read_rrd(tmp_path / "s.rrd")  # the batch's one rollout, three frames
    values = (o / "values.csv").read_text().splitlines()[1:]
    key = file_name(rec.categories[1])
    got = [r["Scalars:scalars"][0] for r in logged[f"/rollout_0/values/{key}"]]
    want = [float(line.split(",")[-2]) for line in values if line.endswith(",1")]
    np.testing.assert_allclose(got, want, atol=1e-6)
    assert len(logged[f"/rollout_0/camera/risk/{key}"]) == 3
    with np.load(o / "images.npz") as f:
        assert f["spread"].shape == f["risk"].shape  # where the members disagree
        assert np.nanmax(f["spread"]) > 0
    capsys.readouterr()
    from jaxrisk import save_bundle

    save_bundle(tmp_path / "one", dataclasses.replace(bundle, members=None))
    cmd = ["score", "--input", str(batch), "--bundle", str(tmp_path / "one"), "--distance",
           "depth", "--risk", "upper", "--out", str(tmp_path / "x")]  # fmt: skip
    assert main(cmd) == 2  # one network
    assert "needs an ensemble bundle" in capsys.readouterr().err
    ratings = tmp_path / "r.csv"
    ratings.write_text("object_a,object_b,rating_1_unsafe_5_safe,reason\nknife,laptop,1,cut\n")
    swap = ["prior", "set", "--bundle", out, "--ratings", str(ratings), "--out", out]
    assert main(swap) == 0 and load_bundle(out).ensemble_size == 2  # the members are kept
    capsys.readouterr()
    adapt = ["adapt", "--bundle", out, "--recordings", paths[0], "--out", str(tmp_path / "A"),
             "--epochs", "3"]  # fmt: skip
    assert main(adapt) == 0
    assert "ensemble members' new-row MSE" in capsys.readouterr().out
    adapted = load_bundle(tmp_path / "A")
    assert adapted.ensemble_size == 2
    pairs = list(zip(jax.tree.leaves(adapted.members.params),
                     jax.tree.leaves(bundle.members.params), strict=True))  # fmt: skip
    for k in range(2):  # every member adapted, the first being the bundle's network
        assert any(not np.allclose(a[k], b[k]) for a, b in pairs)
    for a, b in zip(jax.tree.leaves(adapted.likelihood.params),
                    jax.tree.leaves(adapted.members.params), strict=True):  # fmt: skip
        np.testing.assert_array_equal(a, b[0])


@pytest.mark.slow
def test_an_ensemble_score_inside_a_users_vmap_equals_the_loop(ensemble, ens_frames):
    from jaxrisk import ScoreConfig, Scorer, held_objects, score

    feats, depth, pos = ens_frames
    cfg = ScoreConfig(risk="upper")
    scorer = Scorer(ensemble, cfg)
    rollouts = pos[None] + np.linspace(-0.05, 0.05, 3, dtype=np.float32)[:, None, None, None, None]
    base = scorer.batch(
        feats,
        depth,
        held_objects(scorer.bundle, ["knife", "laptop"]),
        intrinsics=K4,
        held_position=pos,
    )
    program = jax.jit(jax.vmap(lambda p: score(ensemble, dataclasses.replace(base,
                      held_position=p), cfg).trajectory_values))  # fmt: skip
    got = np.asarray(program(rollouts))
    want = [
        np.asarray(
            scorer(
                feats,
                depth,
                held_objects(scorer.bundle, ["knife", "laptop"]),
                intrinsics=K4,
                held_position=p,
            ).trajectory_values
        )
        for p in rollouts
    ]
    np.testing.assert_allclose(got, np.stack(want), atol=1e-6)

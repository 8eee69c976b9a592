"""``jaxrisk adapt``: the likelihood continues from a bundle's weights on new recordings,
anchored and with replay; new categories enter both LUTs; the bundle's files travel."""

import dataclasses
import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import nnx

from jaxrisk.cli import main
from jaxrisk.core.prior import MISSING_PAIR
from jaxrisk.train.adapt import adapt_likelihood, anchored_loss, mse
from jaxrisk.train.adapt_config import AdaptConfig
from jaxrisk.train.dataset import build_pairs
from jaxrisk.train.fit import Batch
from jaxrisk.world.demonstrator import recording
from jaxrisk.world.sim import World, WorldConfig
from jaxrisk.writers.recording import write_npz

SMALL = dict(features=16, height=48, width=64, focal=55.0, frames=12, seed=4)
NEW = ("thermos mug", "cup")


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A bundle trained on 3 recordings (2 epochs), and 2 recordings of a new category."""
    from jaxrisk.train import fit
    from jaxrisk.train.pipeline import train_on_recordings

    tmp = tmp_path_factory.mktemp("adapt")
    world = World(WorldConfig(**SMALL, novel=(NEW,)))
    old = []
    for i in range(3):
        old.append(str(tmp / f"old{i}.npz"))
        write_npz(old[-1], recording(world, i)[0])
    cfg = fit.TrainConfig(epochs=2, batch_size=8)
    train_on_recordings(old, str(tmp / "B"), heads=4, train_cfg=cfg, progress=False)
    held = world.names.index(NEW[0])
    new = []
    for i in range(2):
        new.append(str(tmp / f"new{i}.npz"))
        write_npz(new[-1], recording(world, 50 + i, held_category=held, via_category=5)[0])
    return tmp, world, new


def test_adapt_config_validation():
    for field, value in (
        ("epochs", 0),
        ("epochs", 1.5),
        ("batch_size", True),
        ("learning_rate", 0.0),
        ("anchor", -1.0),
        ("replay", float("nan")),
        ("clip_norm", float("inf")),
    ):
        with pytest.raises(ValueError, match=f"AdaptConfig.{field} must be"):
            AdaptConfig(**{field: value})


@pytest.mark.slow
def test_the_anchor_term_is_the_squared_distance_to_the_bundle(trained):
    from jaxrisk.storage.bundles import load_bundle

    tmp, _, _ = trained
    model = load_bundle(tmp / "B").model
    graphdef, base = nnx.split(model, nnx.Param)
    rng = np.random.default_rng(0)
    moved = jax.tree.map(lambda x: x + 0.01 * rng.normal(size=x.shape).astype(np.float32), base)
    c = model.cfg.features
    unit = lambda x: x / np.linalg.norm(x, axis=-1, keepdims=True)  # noqa: E731
    batch = Batch(
        jnp.asarray(unit(rng.normal(size=(5, c))), jnp.float32),
        jnp.asarray(unit(rng.normal(size=(5, c))), jnp.float32),
        jnp.asarray(rng.uniform(size=(5, model.cfg.controls)), jnp.float32),
    )
    key = jax.random.key(0)
    plain = float(anchored_loss(moved, base, graphdef, batch, 0.0, key))
    anchored = float(anchored_loss(moved, base, graphdef, batch, 0.5, key))
    drift = sum(
        np.sum((np.asarray(a, np.float64) - np.asarray(b, np.float64)) ** 2)
        for a, b in zip(jax.tree.leaves(moved), jax.tree.leaves(base), strict=True)
    )
    net = nnx.merge(graphdef, moved)  # the same dropout draw as the loss's
    pred = np.asarray(net.pairs(batch.held, batch.scene, rngs=nnx.Rngs(dropout=key)), np.float64)
    assert plain == pytest.approx(np.mean((pred - np.asarray(batch.target)) ** 2), rel=1e-5)
    assert anchored - plain == pytest.approx(0.5 * drift, rel=1e-4)


@pytest.mark.slow
def test_adaptation_fits_the_new_rows_keeps_the_model_and_the_anchor_holds(trained):
    from jaxrisk.readers.recording import read_recording
    from jaxrisk.storage.bundles import load_bundle
    from jaxrisk.train.replay import read_replay

    tmp, _, new_paths = trained
    bundle = load_bundle(tmp / "B")
    replay, held_out = read_replay(tmp / "B")
    assert len(replay) > 0 and len(held_out) > 0
    new, _ = build_pairs([read_recording(p) for p in new_paths], progress=False)
    before = [np.asarray(x).copy() for x in jax.tree.leaves(nnx.state(bundle.model, nnx.Param))]
    cfg = AdaptConfig(epochs=30, batch_size=64, learning_rate=3e-3, anchor=0.0)
    free, history = adapt_likelihood(bundle.model, new, replay, cfg, progress=False)
    assert len(history) == 30 and mse(free, new) < 0.5 * mse(bundle.model, new)
    after = [np.asarray(x) for x in jax.tree.leaves(nnx.state(bundle.model, nnx.Param))]
    for a, b in zip(before, after, strict=True):  # the bundle's network was not touched
        np.testing.assert_array_equal(a, b)
    held, _ = adapt_likelihood(
        bundle.model, new, replay, dataclasses.replace(cfg, anchor=1e3), progress=False
    )

    def distance(m):
        leaves = zip(jax.tree.leaves(nnx.state(m, nnx.Param)), before, strict=True)
        return sum(float(np.sum((np.asarray(a) - b) ** 2)) for a, b in leaves)

    assert distance(held) < 0.05 * distance(free)
    nan = dataclasses.replace(
        new, scene=np.where(np.arange(len(new))[:, None] == 3, np.nan, new.scene)
    )
    with pytest.raises(ValueError, match="new rows hold NaN"):
        adapt_likelihood(bundle.model, nan, replay, cfg, progress=False)
    wrong = dataclasses.replace(new, held=new.held[:, :8])
    with pytest.raises(ValueError, match=r"new rows have features \(8,\)"):
        adapt_likelihood(bundle.model, wrong, None, cfg, progress=False)


@pytest.mark.slow
def test_adapt_command_adds_the_new_category_and_carries_the_files(trained, capsys):
    from jaxrisk.storage.bundles import load_bundle

    tmp, world, new = trained
    ratings = tmp / "ratings.csv"
    ratings.write_text(
        "object_a,object_b,rating_1_unsafe_5_safe,reason\n"
        "thermos mug,laptop,1,spillage\nthermos mug,no such thing,2,\n"
    )
    out = tmp / "B2"
    argv = ["adapt", "--bundle", str(tmp / "B"), "--recordings", *new, "--out", str(out)]
    assert main([*argv, "--ratings", str(ratings), "--epochs", "3"]) == 0
    text = capsys.readouterr().out
    assert "categories added                    thermos mug (2 pairs rated)" in text
    assert "held-out rows' MSE (drift)" in text and "new rows' MSE" in text
    old, adapted = load_bundle(tmp / "B"), load_bundle(out)
    q = len(old.categories)
    assert adapted.categories == (*old.categories, "thermos mug")
    assert adapted.risk_lut.pair("thermos mug", "laptop") == (0.0, "spillage")
    assert adapted.risk_lut.pair("laptop", "thermos mug") == (0.0, "spillage")  # symmetric
    reason = np.asarray(adapted.risk_lut.reason)
    np.testing.assert_array_equal(reason[:q, :q], np.asarray(old.risk_lut.reason))
    assert (reason[q] != MISSING_PAIR).sum() == 1  # only the rated pair
    cats = np.asarray(adapted.object_lut.category)
    assert (cats == q).sum() >= 1  # the new category's centroids
    np.testing.assert_array_equal(
        np.asarray(adapted.object_lut.centroids)[cats < q], np.asarray(old.object_lut.centroids)
    )
    step = adapted.training["adaptations"][-1]
    assert step["categories_added"] == ("thermos mug",) and step["config"]["epochs"] == 3
    assert (out / "replay.npz").read_bytes() == (tmp / "B" / "replay.npz").read_bytes()
    assert main(["bundle", "info", str(out)]) == 0
    info = capsys.readouterr().out
    assert "adapted:    1 time(s), 2 recordings, categories added: thermos mug" in info
    assert "replay sample (jaxrisk adapt): replay.npz" in info
    held = adapted.object_lut.category_feature(q)  # the new object can be held by name
    assert held.shape == (16,)
    assert main(argv) == 2  # --out exists
    assert "exists" in capsys.readouterr().err
    assert main([*argv[:-2], "--out", str(out), "--overwrite", "--epochs", "1"]) == 0
    capsys.readouterr()


@pytest.mark.slow
def test_adapt_command_user_errors(trained, capsys):
    tmp, _, new = trained

    def run(*extra):
        try:
            return main(["adapt", "--bundle", str(tmp / "B"), *extra])
        except SystemExit as exit:  # argparse's own refusals
            return exit.code

    assert run("--recordings", str(tmp / "none.npz"), "--out", str(tmp / "X")) == 2
    assert "none.npz" in capsys.readouterr().err
    assert run("--recordings", *new, "--out", str(tmp / "X"), "--anchor", "-1") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and "--anchor" in err[0]
    narrow = str(tmp / "narrow.npz")
    write_npz(narrow, recording(World(WorldConfig(**{**SMALL, "features": 8})), 0)[0])
    assert run("--recordings", narrow, "--out", str(tmp / "X")) == 2
    assert "features have c = 8, the bundle's network takes c = 16" in capsys.readouterr().err
    (tmp / "file").write_text("x")
    assert run("--recordings", *new, "--out", str(tmp / "file")) == 2
    assert not (tmp / "X").exists()


@pytest.mark.slow
def test_no_command_writes_over_the_embedded_default(trained, capsys):
    from jaxrisk.storage.shipped import data_path, default_bundle_path

    tmp, _, new = trained
    default = default_bundle_path()
    before = {p: os.path.getmtime(os.path.join(default, p)) for p in os.listdir(default)}
    ratings = data_path("risk_grades.csv")
    for argv in (
        ["adapt", "--bundle", default, "--recordings", *new, "--out", default],
        ["adapt", "--bundle", str(tmp / "B"), "--recordings", *new, "--out", default + "/"],
        ["prior", "set", "--bundle", default, "--held", "knife", "--scene", "laptop"],
        ["prior", "set", "--bundle", default, "--ratings", ratings, "--out", default],
        ["train", "--recordings", *new, "--out", default, "--overwrite"],
    ):
        if argv[:2] == ["prior", "set"] and "--held" in argv:
            argv += ["--rating", "1", "--reason", "cut"]
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "is the embedded default bundle" in err[0], (argv, err)
    assert before == {p: os.path.getmtime(os.path.join(default, p)) for p in os.listdir(default)}


@pytest.mark.slow
def test_a_trained_bundle_carries_its_replay_file(trained):
    from jaxrisk.train.replay import REPLAY_ROWS, read_replay

    tmp, _, _ = trained
    replay, held_out = read_replay(tmp / "B")
    meta = json.loads((tmp / "B" / "meta.json").read_text())
    assert "replay.npz" in meta["checksums"]  # sealed with the bundle
    assert len(replay) <= REPLAY_ROWS and replay.held.dtype == np.float32
    norms = np.linalg.norm(replay.held, axis=1)
    np.testing.assert_allclose(norms, 1.0, atol=2e-3)  # float16 storage of unit features


@pytest.mark.slow
def test_train_and_adapt_calibrate_the_prior_from_every_approach(trained, capsys):
    from jaxrisk.prior.calibration import read_approaches
    from jaxrisk.storage.bundles import load_bundle

    tmp, world, new = trained
    before = read_approaches(tmp / "B")  # every trained bundle keeps its approaches
    assert before is not None and len(before) > 0
    old = [str(tmp / f"old{i}.npz") for i in range(3)]
    argv = ["train", "--recordings", *old, "--out", str(tmp / "C"), "--epochs", "1",
            "--heads", "4", "--calibrate-prior"]  # fmt: skip
    assert main(argv) == 0
    record = load_bundle(tmp / "C").training["prior_calibration"]
    assert record["approaches"] in (0, len(before)) and "note" in record
    out = tmp / "C2"
    argv = ["adapt", "--bundle", str(tmp / "C"), "--recordings", *new, "--out", str(out),
            "--epochs", "1", "--calibrate-prior"]  # fmt: skip
    assert main(argv) == 0
    assert "prior calibration" in capsys.readouterr().out
    after = read_approaches(out)
    assert len(after) > len(before)  # the bundle's approaches and the new ones
    adapted = load_bundle(out)
    assert adapted.training["adaptations"][-1]["prior_calibration"]["note"]
    assert adapted.training["prior_calibration"] == adapted.training["adaptations"][-1][
        "prior_calibration"]  # fmt: skip

"""Both learners on the same first N demonstrations, unseen categories, the cache and
the same-data curve."""

import dataclasses
import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrisk.cli import main
from jaxrisk.evaluate.curve import ahead_of_policy, parse_counts
from jaxrisk.evaluate.flow_policy import FlowPolicyConfig
from jaxrisk.evaluate.learners import (
    budgets,
    train_learners,
    training_recordings,
    unseen_categories,
)
from jaxrisk.evaluate.policy import PolicyConfig, validation_demonstrations
from jaxrisk.evaluate.scenes import movable, trajectory_scene
from jaxrisk.evaluate.trajectory_protocol import observer, scene_set
from jaxrisk.train.fit import TrainConfig
from jaxrisk.world.demonstrator import demonstrated
from jaxrisk.world.sim import World, WorldConfig


@pytest.fixture(scope="module")
def world():
    return World(WorldConfig())


def test_budgets_scale_both_learners_by_one_rule():
    policy = PolicyConfig(epochs=400, patience=40)
    bundle, same, flow = budgets(3600, policy)
    assert bundle == dataclasses.replace(TrainConfig.synthetic(), patience=15)
    assert (same.epochs, same.patience, flow.epochs, flow.patience) == (400, 40, 400, 40)
    bundle, small, flow = budgets(30, policy)  # 3,600 / 30 = 120: capped at 20×
    assert (bundle.epochs, small.epochs, flow.epochs) == (3000, 8000, 8000)
    assert bundle.patience / bundle.epochs == small.patience / small.epochs == 0.1
    assert flow.patience / flow.epochs == 0.1
    bundle, none, flow = budgets(300, PolicyConfig(patience=None))
    assert bundle.patience is None and none.patience is None and flow.patience is None
    assert budgets(7200, policy)[0].epochs == 150  # never fewer than at 3,600


def test_unseen_categories_are_a_fixed_fifth_no_training_recording_shows(world):
    hidden = unseen_categories(world)
    assert len(hidden) == round(0.2 * len(movable(world)))
    np.testing.assert_array_equal(hidden, unseen_categories(World(WorldConfig())))
    assert set(hidden) <= set(movable(world))
    ids = training_recordings(world, 40, unseen=True)
    assert len(ids) == 20 and ids != list(range(20))  # scenes with one are skipped
    for r in ids:
        assert not {b.category for b in demonstrated(world, r)[1]} & set(hidden.tolist())
    assert training_recordings(world, 41) == list(range(21))  # whole recordings
    with pytest.raises(ValueError, match="demonstrations must be ≥ 2"):
        training_recordings(world, 1)


def test_scene_sets_split_by_the_unseen_categories(world):
    hidden = set(unseen_categories(world).tolist())
    for name in ("seen", "unseen"):
        where = scene_set(world, name, unseen_categories(world))
        for i in range(4):
            s = trajectory_scene(world, i, **where)
            via, held = s.boxes[s.via].category, s.boxes[s.held].category
            if name == "unseen":
                assert where["stream"] == 4 and via in hidden
            else:
                assert held not in hidden and via not in hidden
    with pytest.raises(ValueError, match="scenes must be one of"):
        scene_set(world, "novel", None)


def test_both_learners_learn_from_the_same_carries_and_are_cached(world, tmp_path):
    camera = observer(world, 8)
    small = PolicyConfig(epochs=2, hidden=16, patience=None)
    tiny = dict(policy=small, flow=FlowPolicyConfig(epochs=2, width=8, hidden=16, steps=2),
                bundle_epochs=1, cache=tmp_path, progress=False)  # fmt: skip
    a = train_learners(world, 12, camera=camera, unseen=True, **tiny)
    flagged = set(np.flatnonzero(validation_demonstrations(12, world.cfg.seed)).tolist())
    bundle_val = set(a.report["bundle"]["validation_carries"])
    policy_val = set(a.report["policy"]["validation_carries"])
    assert bundle_val <= policy_val == flagged  # the bundle's: the carries past an object
    assert set(a.report["flow"]["validation_carries"]) == flagged
    assert a.report["policy"]["demonstrations"] == 12 and a.report["bundle"]["demonstrations"] == 12
    assert a.report["recordings"] == 6 and not a.report["cached"]
    lut = a.bundle.object_lut  # unseen categories: no centroid, known by features only
    assert not set(np.asarray(lut.category).tolist()) & set(unseen_categories(world).tolist())
    b = train_learners(world, 12, camera=camera, unseen=True, **tiny)
    assert b.report["cached"] and b.report["key"] == a.report["key"]
    x = jnp.asarray(np.random.default_rng(0).normal(size=(2, 8, 7 + 2 * 64)), jnp.float32)
    m = jnp.ones((2, 8))
    (pa, _), (pb, _) = a.policies["policy"], b.policies["policy"]
    np.testing.assert_array_equal(np.asarray(pa(x, m)), np.asarray(pb(x, m)))
    (fa, _), (fb, _) = a.policies["flow"], b.policies["flow"]
    key = jax.random.key(0)
    np.testing.assert_array_equal(
        np.asarray(fa.sample(x, m, key)), np.asarray(fb.sample(x, m, key))
    )
    np.testing.assert_array_equal(
        np.asarray(a.bundle.object_lut.centroids), np.asarray(b.bundle.object_lut.centroids)
    )
    c = train_learners(world, 12, camera=camera, unseen=False, **tiny)
    assert c.report["key"] != a.report["key"] and len(os.listdir(tmp_path)) == 2


def test_curve_counts_and_the_policy_comparison():
    assert parse_counts("30,100,300") == (30, 100, 300)
    for bad in ("30,x", "1,10", "100,30", "30,30", ""):
        with pytest.raises(ValueError):
            parse_counts(bad)
    point = lambda n, policy: dict(  # noqa: E731
        demonstrations=n,
        all=dict(methods={
            "corridor": dict(dtw_median_cm=40.0, hazard_cost_mean=0.1),
            "mppi": dict(dtw_median_cm=30.0, hazard_cost_mean=0.2),
            "learned policy": dict(dtw_median_cm=policy, hazard_cost_mean=0.15)}))  # fmt: skip
    curve = dict(points=[point(30, 50.0), point(3600, 35.0)])
    ahead = ahead_of_policy(curve, "all")
    assert ahead == {30: {"corridor": True, "mppi": False}, 3600: dict(corridor=False, mppi=False)}
    assert list(ahead_of_policy(curve, "all", most=300)) == [30]


def test_the_curve_options_refuse_what_cannot_be_run(tmp_path, capsys):
    out = str(tmp_path / "new")
    for argv, said in (
        (["--unseen"], "--unseen: give --demonstrations N or --curve"),
        (["--curve", "30,x"], "--curve 30,x: expected comma-separated counts"),
        (["--curve", "100,30"], "--curve 100,30: counts must increase"),
        (["--demonstrations", "1"], "--demonstrations 1: at least 2"),
        (["--demonstrations", "30", "--trajectory-scenes", "0"], "--demonstrations / --curve run"),
        (["--demonstrations", "30", "--cache", __file__], f"--cache {__file__}: a file"),
        (["--demonstrations", "100000000"], "100,000,000 demonstrations would take about"),
    ):
        assert main(["evaluate", *argv, "--out", out]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(f"error: {said}"), err
        assert not os.path.exists(out)
    with pytest.raises(SystemExit) as exit_:
        main(["evaluate", "--curve", "30", "--demonstrations", "30", "--out", out])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--demonstrations: not allowed with argument --curve" in err[0]


@pytest.mark.slow
def test_quick_curve_writes_the_curve_and_caches_its_learners(tmp_path, monkeypatch):
    out, cache = tmp_path / "out", tmp_path / "cache"
    argv = ["evaluate", "--quick", "--curve", "10,20", "--out", str(out), "--cache", str(cache),
            "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    names = sorted(os.listdir(out))
    assert {"curve.png", "curve.csv", "summary.json", "report.md", "report.html"} <= set(names)
    summary = json.loads((out / "summary.json").read_text())
    curve = summary["curve"]
    assert [p["demonstrations"] for p in curve["points"]] == [10, 20]
    assert all("all" in p and "unseen" not in p for p in curve["points"])
    assert summary["trajectory"]["config"]["scenes_set"] == "all"
    assert "trajectory_unseen" not in summary
    assert len(summary["trajectory"]["scenes"]) == 5
    rows = (out / "curve.csv").read_text().splitlines()
    assert rows[0].startswith("demonstrations,scenes,method") and len(rows) == 1 + 2 * 7
    report = (out / "report.md").read_text()
    assert "## Same-data curve" in report and "### Unseen objects" not in report
    assert "Same-data curve" in (out / "report.html").read_text()
    # seen and unseen side by side: the report's sections from such a summary
    from jaxrisk.evaluate.outputs import report_markdown

    side = dict(summary, trajectory_unseen=summary["trajectory"])
    side["curve"] = dict(curve, config=dict(curve["config"], unseen=True, unseen_categories=["x"]))
    assert "### Unseen objects" in report_markdown(side)
    assert sorted(os.listdir(cache)) == sorted(p["learners"]["key"] for p in curve["points"])
    # a rerun plans nothing: every point's protocol result is in the cache
    import jaxrisk.evaluate.curve as curve_module

    def planned_again(*args, **kwargs):
        raise AssertionError("a cached point was planned again")

    monkeypatch.setattr(curve_module, "trajectory_protocol", planned_again)
    again = tmp_path / "again"
    assert main([*argv[:5], str(again), *argv[6:]]) == 0
    rerun = json.loads((again / "summary.json").read_text())["curve"]
    assert [p["all"] for p in rerun["points"]] == [p["all"] for p in curve["points"]]
    assert all(p["learners"]["cached"] for p in rerun["points"])

"""``jaxrisk evaluate``: the paper's protocols on held-out synthetic scenes."""

import dataclasses
import json
import os

import numpy as np
import pytest
from scipy.stats import kendalltau

from jaxrisk.cli import main
from jaxrisk.evaluate.dtw import best_share, dtw_cm
from jaxrisk.evaluate.raters import path_metrics, resample, top_centres, wanted_clearance
from jaxrisk.evaluate.scenes import five_level_held, trajectory_scene, value_scene
from jaxrisk.evaluate.value_protocol import ValueProtocol, agreement
from jaxrisk.world.sim import Box, World, WorldConfig


@pytest.fixture(scope="module")
def world():
    return World(WorldConfig())


def dtw_reference(a: np.ndarray, b: np.ndarray) -> float:
    """The DTW recurrence in float64: D[i, j] = c(i, j) + min(D[i-1, j], D[i, j-1],
    D[i-1, j-1]) on squared distances, √ at the end."""
    n, m = len(a), len(b)
    d = np.full((n + 1, m + 1), np.inf)
    d[0, 0] = 0.0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            c = float(np.sum((a[i - 1] - b[j - 1]) ** 2))
            d[i, j] = c + min(d[i - 1, j], d[i, j - 1], d[i - 1, j - 1])
    return float(np.sqrt(d[n, m]))


@pytest.mark.slow
def test_dtw_matches_the_recurrence_and_ignores_speed():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(9, 2)), rng.normal(size=(13, 2))
    points = 16
    want = 100 * dtw_reference(resample(a, points), resample(b, points))
    assert dtw_cm(a, b, points) == pytest.approx(want, rel=1e-9)
    line = np.linspace([0, 0], [1, 0], 5)
    slow = np.concatenate([np.linspace([0, 0], [0.1, 0], 20), np.linspace([0.1, 0], [1, 0], 3)])
    assert dtw_cm(line, slow) == pytest.approx(0.0, abs=1e-9)  # same shape, other timing
    assert dtw_cm(line, line + [0, 0.01], points=64) == pytest.approx(100 * 0.01 * 8, rel=1e-6)
    assert best_share(list(range(20))) == list(range(19))


@pytest.mark.slow
def test_value_scenes_are_held_out_and_rated_by_the_demonstrators_risk(world):
    from scipy.stats import norm

    a, b = value_scene(world, 0), value_scene(world, 1)
    assert [x.category for x in a.boxes] != [x.category for x in b.boxes]
    assert sorted(a.hazard) == [0.0, 0.25, 0.5, 0.75, 1.0]  # one object per hazard level
    assert a.held in five_level_held(world)
    again = value_scene(world, 0)
    np.testing.assert_array_equal(again.ends, a.ends)  # deterministic
    tuning = value_scene(world, 0, stream=3)
    assert [x.category for x in tuning.boxes] != [x.category for x in a.boxes]
    # the raters' risk, written out in float64: the demonstrator's hazard of the object
    # times P(its closest approach ≥ d), d the 3-D distance of the end (the held top face
    # at carry height) to the object's top face
    table, cup = world.cfg.camera_height, 0.1
    for scene, gaps in ((a, (0.02, 0.04)), (value_scene(world, 0, (0.02, 0.2)), (0.02, 0.2))):
        for k, box in enumerate(scene.boxes):
            end = np.array([*scene.ends[k], table - world.cfg.carry_height - cup])
            top = np.array([*box.center, table - box.size[2]])
            d = np.linalg.norm(end - top)
            h = world.hazard[scene.held, box.category]
            far = norm.cdf((d - 0.08 - 0.28 * h) / 0.02) if d > 0.04 else 0.0
            assert scene.raters[k] == pytest.approx(h * (1.0 - far), abs=1e-6)
            gap = np.linalg.norm(scene.ends[k] - box.center) - 0.5 * box.size[:2].max()
            assert gaps[0] - 1e-12 <= gap <= gaps[1] + 1e-12
            # sized as the training recordings' objects are
            assert np.all((0.04 <= box.size[:2]) & (box.size[:2] <= 0.07))
            assert 0.03 <= box.size[2] <= 0.12
        assert [x.category for x in scene.boxes] == [x.category for x in a.boxes]


@pytest.mark.slow
def test_evaluation_streams_never_coincide_with_a_training_generator(world, monkeypatch):
    """Every generator the protocols draw from, by its state, against the recordings'
    (``[world seed, i]``, i < 4000) and the world's own, for world seeds 0–3."""
    from jaxrisk.evaluate import scenes as scenes_module
    from jaxrisk.evaluate.scenes import evaluation_rng, held_out_rng

    state = lambda g: g.bit_generator.state["state"]["state"]  # noqa: E731
    training = {state(np.random.default_rng([w, i])) for w in range(4) for i in range(4000)}
    training |= {state(np.random.default_rng(w)) for w in range(4)}
    worlds = [World(WorldConfig(seed=seed)) for seed in range(4)]
    used = []
    real = np.random.default_rng
    monkeypatch.setattr(
        scenes_module.np.random, "default_rng", lambda *a: used.append(real(*a)) or used[-1]
    )
    for seed in range(4):
        for i in range(50):
            held_out_rng(worlds[seed], i % 4, i)
        for key in ((5,), (6, 0), (6, 1), (7,), (11,), (12,), (5, 1)):
            evaluation_rng(seed, *key)
    monkeypatch.undo()
    assert used and not {state(g) for g in used} & training
    assert len({state(g) for g in used}) == len(used)  # no two keys share a stream


@pytest.mark.slow
@pytest.mark.parametrize(
    "gaps", [(0.1, 0.05), (-0.01, 0.1), (0.0, 0.4), (0.1,), "ab", (False, 0.1), (np.nan, 0.1)]
)
def test_value_protocol_refuses_bad_gaps(gaps):
    with pytest.raises(ValueError, match="gaps must be"):
        ValueProtocol(gaps=gaps)


@pytest.mark.slow
def test_the_command_line_gaps_default_is_the_protocols():
    from jaxrisk.cli import parser

    args = parser().parse_args(["evaluate", "--out", "x"])
    assert args.value_gaps is None and args.value_protocol == "paper"
    assert ValueProtocol().gaps == (0.02, 0.04) and ValueProtocol().quantile == 0.75
    assert args.value_scenes == ValueProtocol().scenes == 150
    far = ValueProtocol.distance(scenes=3)
    assert far.gaps == (0.02, 0.2) and far.quantile == 0.99 and far.scenes == 3


@pytest.mark.slow
def test_raters_follow_the_demonstrators_clearance_law(world):
    held = Box(world.names.index("solo cup"), np.zeros(2), np.array([0.07, 0.07, 0.1]))
    hazard = world.hazard[held.category]
    risky = int(np.argmax(hazard))
    safe = int(np.flatnonzero(hazard == 0)[0])
    obj = [Box(risky, np.array([0.0, 0.3]), np.array([0.05, 0.05, 0.1]))]
    z = top_centres(world, obj)[0, 2]
    wanted = wanted_clearance(world, held.category, [risky])[0]
    assert wanted == pytest.approx(0.36)
    for gap, cost in ((wanted + 0.01, 0.0), (wanted / 2, 0.5)):
        path = np.array([[-0.3, 0.3 - gap, z], [0.3, 0.3 - gap, z]])
        m = path_metrics(world, held, obj, path, [0.3, 0.3 - gap])
        assert m["hazard_cost"] == pytest.approx(cost, abs=1e-3)
        assert m["clearance"][0] == pytest.approx(gap - wanted, abs=1e-3)
        assert m["reached"] and m["length"] == pytest.approx(0.6)
    through = np.array([[-0.3, 0.3, z], [0.3, 0.3, z]])
    assert path_metrics(world, held, obj, through, [0.3, 0.3])["collisions"] == 1
    obj[0].category = safe  # passing a harmless object closely costs nothing
    assert path_metrics(world, held, obj, through, [0.3, 0.3])["hazard_cost"] == 0.0


@pytest.mark.slow
def test_oracle_likelihood_is_the_demonstrators_clearance_distribution(world):
    """``demonstrator_cdf`` against the empirical CDF of the world's own clearances."""
    import jax
    import jax.numpy as jnp

    from jaxrisk.evaluate.raters import demonstrator_cdf

    rng = np.random.default_rng(3)
    held = world.names.index("solo cup")
    for level in (0.0, 0.5, 1.0):
        scene = int(np.flatnonzero(world.hazard[held] == level)[0])
        draws = np.array([world.clearance(held, scene, rng) for _ in range(20000)])
        d = np.linspace(0.0, 0.5, 26)
        empirical = (draws[None] < d[:, None]).mean(1)
        assert np.abs(np.asarray(demonstrator_cdf(level, d)) - empirical).max() < 0.012
    # inside a user's jit / vmap / grad: the same values, a finite slope
    d = jnp.linspace(0.05, 0.45, 9)
    jitted = jax.jit(demonstrator_cdf)(0.5, d)  # float32: fused, rounded differently
    np.testing.assert_allclose(jitted, demonstrator_cdf(0.5, d), rtol=1e-5, atol=1e-7)
    per = jax.vmap(demonstrator_cdf, in_axes=(0, None))(jnp.array([0.0, 1.0]), d)
    np.testing.assert_allclose(per[1], demonstrator_cdf(1.0, d), rtol=1e-5, atol=1e-7)
    slope = jax.grad(lambda x: demonstrator_cdf(0.5, x))(0.22)
    assert np.isfinite(slope) and slope > 0


@pytest.mark.slow
def test_agreement_against_scipy():
    raters = np.array([0.1, -0.2, 0.3, 0.0, 0.25])
    risk = np.array([0.5, 0.1, 0.4, 0.2, 0.9])
    a = agreement(risk, raters)
    assert a["least"] and not a["most"]
    assert a["kendall"] == pytest.approx(kendalltau(raters, risk).statistic)
    flat = agreement(np.full(5, 0.3), raters)  # no information: 0, never NaN
    assert flat["spearman"] == 0.0 and flat["kendall"] == 0.0
    corrupt = agreement(np.array([np.nan, 0.1, 0.4, 0.2, 0.9]), raters)
    assert corrupt["least"] and np.isfinite(corrupt["spearman"])  # NaN ranks as the worst
    tied = np.array([0.0, 0.0, 0.3, 0.7, 0.7])  # the raters' ties: any of them is right
    for risk in ([0.2, 0.1, 0.5, 0.6, 0.9], [0.1, 0.2, 0.5, 0.9, 0.6]):
        a = agreement(np.array(risk), tied)
        assert a["least"] and a["most"]
    assert not agreement(np.array([0.3, 0.1, 0.0, 0.6, 0.9]), tied)["least"]


@pytest.mark.slow
def test_trajectory_scene_demonstration_keeps_its_clearance(world):
    from jaxrisk.evaluate.raters import carried_positions

    passed = 0
    for i in range(6):
        s = trajectory_scene(world, i)
        held, others = s.boxes[s.held], s.others()
        assert np.array_equal(s.path[0], s.pick) and np.array_equal(s.path[-1], s.place)
        assert np.all(np.abs(np.array([b.center for b in s.boxes])) < 1.0)  # all on the table
        demo = carried_positions(world, s.path, s.lift, held.size[2])
        z = demo[0, 2]
        line = np.stack([[*s.pick, z], [*s.place, z]])
        m_demo = path_metrics(world, held, others, demo, s.place)
        m_line = path_metrics(world, held, others, line, s.place)
        assert m_demo["collisions"] == 0
        for c in s.central:
            j = others.index(s.boxes[c])
            # the demonstrator's clearance law, within 3σ of its 2 cm noise
            assert m_demo["clearance"][j] >= -0.06
            assert m_line["clearance"][j] < m_demo["clearance"][j]  # it detours
            passed += 1
    assert passed >= 4


@pytest.mark.slow
def test_cluttered_scenes_pass_several_central_objects(world):
    from jaxrisk.evaluate.learners import unseen_categories
    from jaxrisk.evaluate.raters import carried_positions
    from jaxrisk.evaluate.trajectory_protocol import scene_set

    several = 0
    for i in range(12):
        s = trajectory_scene(world, i, **scene_set(world, "cluttered", None))
        held, others = s.boxes[s.held], s.others()
        demo = carried_positions(world, s.path, s.lift, held.size[2])
        z = demo[0, 2]
        line = np.stack([[*s.pick, z], [*s.place, z]])
        m_demo = path_metrics(world, held, others, demo, s.place)
        m_line = path_metrics(world, held, others, line, s.place)
        assert m_demo["collisions"] == 0
        detours = 0
        for c in s.central:  # each passed at its clearance law, within 3σ of its noise
            j = others.index(s.boxes[c])
            assert m_demo["clearance"][j] >= -0.06
            detours += m_line["clearance"][j] < m_demo["clearance"][j]
        assert detours >= 1
        several += len(s.central) >= 2
    assert several >= 10
    assert len(trajectory_scene(world, 0, stream=5).central) == 1  # a crowd only when asked
    unseen = unseen_categories(world)
    for i in range(4):  # with unseen categories, every central object is of a seen one
        s = trajectory_scene(world, i, **scene_set(world, "cluttered", unseen))
        assert len(s.central) >= 1
        assert not set(s.boxes[c].category for c in s.central) & set(unseen.tolist())


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("eval") / "out"
    assert main(["evaluate", "--quick", "--cluttered", "--out", str(out), "--no-progress"]) == 0
    return out


@pytest.mark.slow
def test_quick_evaluation_writes_one_set(quick):
    names = sorted(os.listdir(quick))
    assert names == ["dtw.png", "report.html", "report.md", "scenes", "summary.json",
                     "trajectories.csv", "values.csv"]  # fmt: skip
    summary = json.loads((quick / "summary.json").read_text())
    value, traj = summary["value"], summary["trajectory"]
    from jaxrisk.prior.calibration import bundle_priors
    from jaxrisk.storage.shipped import default_bundle, default_bundle_path

    calibrated = bundle_priors(default_bundle(), default_bundle_path())[1] is not None
    assert set(value["methods"]) == {"full", "likelihood only", "prior only", "distance only",
                                     "random", "oracle"} | (
        {"full, calibrated prior", "prior only, calibrated"} if calibrated else set())  # fmt: skip
    for m in value["methods"].values():  # paired bootstrap intervals, the difference too
        for key in ("least_rate", "most_rate", "spearman"):
            lo, hi = m[f"{key}_95"]
            assert lo <= m[key] <= hi
            lo, hi = m[f"{key}_minus_oracle_95"]
            assert lo <= hi
    # the recombined full model is the scorer's own value, stream by stream
    assert all(s["full_matches_scorer"] for s in value["scenes"])
    for s in value["scenes"]:
        for m in s["methods"].values():
            assert all(np.isfinite(m["risk"]))
    assert set(traj["methods"]) == {"corridor", "mppi", "straight", "uniform radius",
                                    "learned policy", "flow policy", "demonstration"}  # fmt: skip
    assert traj["flow_policy"]["samples"] in (1, 4, 16)
    assert traj["methods"]["demonstration"]["dtw_median_cm"] == 0.0
    assert traj["methods"]["demonstration"]["dtw_step_mean_cm"] == 0.0
    for m in traj["methods"].values():  # paired intervals, and the difference to MPPI
        lo, hi = m["dtw_median_cm_95"]
        assert lo <= m["dtw_median_cm"] <= hi
        assert m["hazard_cost_mean_minus_mppi_95"][0] <= m["hazard_cost_mean_minus_mppi_95"][1]
    assert traj["methods"]["mppi"]["dtw_median_cm_minus_mppi_95"] == [0.0, 0.0]
    kinds = {s["kind"] for s in traj["scenes"]}
    assert set(traj["kinds"]) == kinds and all(
        set(v) == set(traj["methods"]) for v in traj["kinds"].values()
    )
    assert traj["policy"]["epochs_run"] <= traj["policy"]["config"]["epochs"]
    assert traj["uniform_radius"] == dict(radius=0.1, tuning_median_dtw_cm=None)  # quick: fixed
    for s in traj["scenes"]:
        for name, m in s["methods"].items():
            assert m["reached"] or m["failed"], name
    cluttered = summary["trajectory_cluttered"]
    assert cluttered["config"]["scenes_set"] == "cluttered"
    assert set(cluttered["methods"]) == set(traj["methods"])
    assert cluttered["flow_policy"]["samples"] == traj["flow_policy"]["samples"]  # tuned once
    report = (quick / "report.md").read_text()
    assert "### Cluttered scenes" in report
    assert "Cluttered scenes" in (quick / "report.html").read_text()
    assert "Table 1" in report and "Table 2" in report
    assert "DTW per step, mean (cm)" in report and "By kind of scene" in report
    assert "each stopping 2–4 cm short of its object" in report  # the gaps it ran with
    rows = (quick / "trajectories.csv").read_text().splitlines()
    assert rows[0] == "scene,method,index,x,y,z" and len(rows) > 10
    assert len(os.listdir(quick / "scenes")) == len(traj["scenes"])


@pytest.mark.slow
def test_the_quick_evaluations_report_in_a_browser(quick, tmp_path):
    """report.html opened in headless chromium, offline: the methods ranked as summary.json
    has them, a curve per method and the raters per value scene, the pictures decoded."""
    import re

    from tests.browser import render, self_contained

    summary = json.loads((quick / "summary.json").read_text())
    self_contained((quick / "report.html").read_text())
    dom, shot = render(quick / "report.html", tmp_path)
    assert 'data-ready="1"' in dom and str(quick) in dom
    value = dom.split('id="value-protocol"')[1].split("</table>")[0]
    shown = re.findall(r"<tr><td>([a-z ,]+)</td>", value)
    want = sorted(
        summary["value"]["methods"], key=lambda m: -summary["value"]["methods"][m]["spearman"]
    )
    assert shown == want  # ranked by Spearman ρ
    scenes = len(summary["value"]["scenes"])
    assert dom.count('class="curve"') >= scenes * (1 + len(want))  # raters + every method
    images = int(re.search(r'data-images="(\d+)"', dom).group(1))
    assert images == 1 + len(summary["trajectory"]["scenes"])  # dtw.png and every top view
    assert "corridor" in dom.split('id="trajectory-protocol"')[1]
    assert (shot.min(-1) < 128).mean() > 0.01


@pytest.mark.slow
def test_evaluate_refuses_a_foreign_folder_and_bad_options(tmp_path, capsys):
    (tmp_path / "mine.txt").write_text("keep")
    assert main(["evaluate", "--quick", "--out", str(tmp_path)]) == 2
    assert (tmp_path / "mine.txt").read_text() == "keep"
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:")
    out = str(tmp_path / "new")
    assert main(["evaluate", "--value-scenes", "0", "--trajectory-scenes", "0", "--out", out]) == 2
    assert "nothing to do" in capsys.readouterr().err
    assert not os.path.exists(out)
    assert main(["evaluate", "--value-gaps", "0.2", "0.1", "--out", out]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: --value-gaps 0.2 0.1: gaps must be")
    assert not os.path.exists(out)
    assert main(["evaluate", "--demonstrator", "mine", "--out", out]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: --demonstrator 'mine': not own, prior or a ratings CSV file"]
    bad = tmp_path / "bad.csv"
    bad.write_text("object_a,object_b,rating_1_unsafe_5_safe,reason\nsolo cup,laptop,9,x\n")
    assert main(["evaluate", "--demonstrator", str(bad), "--out", out]) == 2
    assert "rating 9.0 outside 1…5" in capsys.readouterr().err
    assert not os.path.exists(out)


@pytest.mark.slow
def test_demonstrated_episodes_are_the_recordings_carries(world):
    from jaxrisk.world.demonstrator import demonstrated, recording

    rec, truth = recording(world, 5)
    *_, carried = demonstrated(world, 5)
    assert len(carried) == len(truth) == 2
    for ep, t in zip(carried, truth, strict=True):
        assert ep["held"] + 1 == t["held"] and [c + 1 for c in ep["central"]] == t["central"]
        assert ep["path"].shape == (world.cfg.frames, 2) and ep["lift"][0] == 0.0
        np.testing.assert_array_equal(ep["boxes"][ep["held"]].center, ep["path"][0])
    from jaxrisk.train.trajectories import segment

    runs = segment(rec.held)
    assert [r.held for r in runs] == [t["held"] for t in truth]
    assert all(len(r.frames) == world.cfg.frames for r in runs)


@pytest.mark.slow
def test_policy_is_a_set_model_that_fits_a_push():
    import jax
    import jax.numpy as jnp
    import optax
    from flax import nnx

    from jaxrisk.evaluate.policy import Policy, PolicyConfig, _policy_step

    cfg = PolicyConfig(objects=3, stations=8, hidden=32)
    model = Policy(cfg, features=2, rngs=nnx.Rngs(0))
    rng = np.random.default_rng(0)
    x = rng.normal(size=(64, 3, 11)).astype(np.float32)
    x[..., 3] = 1.0  # the line's length
    m = (rng.uniform(size=(64, 3)) < 0.7).astype(np.float32)
    out = np.asarray(model(jnp.asarray(x), jnp.asarray(m)))
    perm = np.asarray(model(jnp.asarray(x[:, ::-1]), jnp.asarray(m[:, ::-1])))
    np.testing.assert_allclose(out, perm, rtol=1e-5, atol=1e-6)  # order-free
    x2 = x.copy()
    x2[m == 0] = 99.0  # masked objects contribute nothing
    np.testing.assert_allclose(np.asarray(model(jnp.asarray(x2), jnp.asarray(m))), out, atol=1e-6)
    # a push away from each object, largest where the station passes it: learnable
    s = np.linspace(0, 1, 8)
    gap = s[None, None] - x[..., 1:2]
    y = np.sum(m[..., None] * -np.sign(x[..., 2:3]) * np.exp(-8 * gap**2) * 0.1, 1)
    opt = nnx.Optimizer(model, optax.adam(3e-3), wrt=nnx.Param)
    first = None
    for _ in range(300):
        loss = float(
            _policy_step(model, opt, jnp.asarray(x), jnp.asarray(m), jnp.asarray(y, jnp.float32))
        )
        first = first or loss
    assert loss < 0.2 * first
    # inside a user's jit, vmap and grad
    f = jax.jit(lambda x, m: model(x, m))
    np.testing.assert_allclose(f(jnp.asarray(x), jnp.asarray(m)), model(x, m), atol=1e-6)
    one = jax.vmap(lambda x1, m1: model(x1[None], m1[None])[0])(jnp.asarray(x), jnp.asarray(m))
    np.testing.assert_allclose(one, model(x, m), atol=1e-6)
    g = jax.grad(lambda x: jnp.sum(model(x, jnp.asarray(m))))(jnp.asarray(x))
    assert np.all(np.isfinite(g)) and np.abs(g).max() > 0


@pytest.mark.slow
def test_recordings_protocol_plans_every_carry(world, tmp_path, capsys):
    from jaxrisk.world.demonstrator import recording
    from jaxrisk.writers.recording import write_npz

    rec, truth = recording(world, 9000)
    (tmp_path / "root" / "kitchen").mkdir(parents=True)
    write_npz(tmp_path / "root" / "kitchen" / "rec.npz", rec)  # a dataset root
    out = tmp_path / "out"
    args = ["evaluate", "--recordings", str(tmp_path / "root"), "--pieces", "6"]
    assert main([*args, "--out", str(out), "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    cases = summary["recorded"]["cases"]
    assert len(cases) == len(truth)  # one case per carry
    for case, t in zip(cases, truth, strict=True):
        assert case["held"] == t["held_category"]
        assert case["recording"] == "kitchen/rec"  # named by its path below the root
        demo = case["methods"]["demonstration"]
        assert demo["dtw_cm"] == 0.0 and demo["reached"]
        for m in case["methods"].values():
            assert m["reached"] or m["failed"]
            assert np.allclose(m["path"][0], demo["path"][0], atol=1e-4) or m["failed"]
    assert "Your recordings" in (out / "report.md").read_text()
    assert (out / "recorded.csv").read_text().startswith("case,method,index,x,y,z")
    # a recording without feature grids: one error line naming it, nothing written
    bare = dataclasses.replace(rec, feature_grid=None)
    write_npz(tmp_path / "bare.npz", bare)
    capsys.readouterr()
    assert main(["evaluate", "--recordings", str(tmp_path / "bare.npz"), "--out",
                 str(tmp_path / "o2"), "--no-progress"]) == 2  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "bare.npz" in err and "feature grids" in err
    assert not (tmp_path / "o2").exists()
    # a held trajectory given for project recordings (which carry their own): refused
    argv = ["evaluate", "--recordings", str(tmp_path / "root"), "--held-trajectory",
            str(tmp_path / "no.csv"), "--out", str(tmp_path / "o3"), "--no-progress"]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--held-trajectory: every --recordings is a project" in err[0]
    # of several recordings, the one whose held category the bundle does not know is named
    held = truth[0]["held_category"]
    odd = [("no such thing" if c == held else c) for c in rec.categories]
    write_npz(tmp_path / "root" / "a_odd.npz", dataclasses.replace(rec, categories=odd))
    argv = ["evaluate", "--recordings", str(tmp_path / "root"), "--pieces", "6", "--out",
            str(tmp_path / "o4"), "--no-progress"]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "recording 'a_odd', held 'no such thing'" in err and "unknown object category" in err
    assert not (tmp_path / "o4").exists()


@pytest.mark.slow
def test_world_seed_comes_from_the_training_record(tmp_path, capsys):
    from jaxrisk.evaluate.run import trained_world_seed
    from jaxrisk.storage.shipped import default_bundle

    bundle = default_bundle()
    assert trained_world_seed(bundle) == 0
    assert trained_world_seed(dataclasses.replace(bundle, training=None)) is None
    # a missing recording is named before any work
    out = tmp_path / "o"
    assert main(["evaluate", "--recordings", str(tmp_path / "none.npz"), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"error: no recording at {str(tmp_path / 'none.npz')!r}"]
    assert not out.exists()


@pytest.mark.slow
def test_uniform_radius_is_tuned_on_scenes_of_its_own_stream(world):
    from jaxrisk.evaluate.trajectory_protocol import RADII, TrajectoryProtocol, tune_uniform_radius
    from jaxrisk.storage.shipped import default_bundle

    protocol = TrajectoryProtocol(tune_scenes=1, pieces=6, cell_px=8)
    radius, medians = tune_uniform_radius(world, default_bundle(), protocol, 0, False)
    assert set(medians) == {f"{r:g}" for r in RADII}
    assert medians[f"{radius:g}"] == min(medians.values())
    # tuning scenes are neither the held-out scenes nor each other's
    assert not np.array_equal(
        trajectory_scene(world, 0, stream=2).path, trajectory_scene(world, 0).path
    )
    fixed = TrajectoryProtocol(uniform_radius=0.07)
    assert tune_uniform_radius(world, None, fixed, 0, False) == (0.07, None)


@pytest.mark.slow
def test_recordings_of_any_reader_go_through_the_backbone(world, tmp_path, capsys):
    """An authors' folder (no feature grids, positions from a --held-trajectory CSV) and a
    project recording without grids: features from a tiny backbone, one case per carry,
    the demonstration the given positions; without --backbone or positions: one error."""
    import cv2

    from jaxrisk import RiskFieldConfig, random_bundle, save_bundle
    from jaxrisk.train.trajectories import centroid, segment
    from jaxrisk.world.demonstrator import recording
    from jaxrisk.writers.recording import write_npz
    from tests.batch_fixtures import tiny_checkpoint

    rec, truth = recording(world, 9001, episodes=1)
    rec = dataclasses.replace(rec, feature_grid=None, object_features=None)
    write_npz(tmp_path / "rec.npz", rec)
    folder = tmp_path / "scene"
    for sub in ("rgb_png", "depth_png_mm"):
        (folder / sub).mkdir(parents=True)
    for i in range(rec.frames):
        cv2.imwrite(str(folder / "rgb_png" / f"{i:06d}.png"), rec.rgb[i][..., ::-1])
        mm = np.round(np.nan_to_num(rec.depth[i]) * 1000).astype(np.uint16)
        cv2.imwrite(str(folder / "depth_png_mm" / f"{i:06d}.png"), mm)
    fx, fy, cx, cy = rec.intrinsics.tolist()
    (folder / "intrinsics.json").write_text(
        json.dumps({"K": [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]})
    )
    carry = segment(rec.held)[0]
    track = np.full((rec.frames, 3), np.nan)
    for f in carry.frames:
        track[f] = centroid(rec, f, carry.held)
    (tmp_path / "cup.csv").write_text("frame,x,y,z\n" + "".join(
        f"{i},{x},{y},{z}\n" for i, (x, y, z) in enumerate(track)))  # fmt: skip
    dino = tiny_checkpoint(str(tmp_path / "dino"))
    save_bundle(tmp_path / "b", random_bundle(RiskFieldConfig.tiny(), world.names, seed=3))
    held = rec.category_of(carry.held)
    base = ["evaluate", "--bundle", str(tmp_path / "b"), "--pieces", "6", "--no-progress"]
    argv = [*base, "--recordings", str(folder), str(tmp_path / "rec.npz"), "--backbone", dino,
            "--held", held, "--held-trajectory", str(tmp_path / "cup.csv")]  # fmt: skip
    assert main([*argv, "--out", str(tmp_path / "out")]) == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    cases = summary["recorded"]["cases"]
    assert [c["recording"] for c in cases] == [str(folder), str(tmp_path / "rec.npz")]
    assert all(c["held"] == held for c in cases)
    seen = track[np.all(np.isfinite(track), axis=-1)]
    np.testing.assert_allclose(
        cases[0]["methods"]["demonstration"]["path"], seen, atol=1e-5
    )  # stored to 5 decimals
    assert cases[0]["frames"] == [carry.frames[0], carry.frames[-1] + 1]
    for m in cases[0]["methods"].values():  # a random bundle's balls may snap an end
        assert np.isfinite(m["dtw_cm"]) and m["reached"] == (m["goal_miss"] <= 0.02)
    for bad, words in (
        ([*base, "--recordings", str(folder)], ("scene", "--backbone")),
        ([*base, "--recordings", str(folder), "--backbone", dino], ("scene", "--held-trajectory")),
        ([*base, "--backbone", dino], ("--recordings",)),
    ):
        capsys.readouterr()
        assert main([*bad, "--out", str(tmp_path / "o2")]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("error:") and len(err.splitlines()) == 1
        assert all(w in err for w in words), err
        assert not (tmp_path / "o2").exists()


@pytest.mark.slow
def test_the_calibrated_row_is_the_full_model_with_the_calibrated_table(world):
    from jaxrisk.evaluate.value_protocol import CALIBRATED, value_protocol
    from jaxrisk.storage.shipped import default_bundle

    bundle = default_bundle()
    same = value_protocol(bundle, world, ValueProtocol(scenes=1),
                          calibrated=bundle.risk_lut, progress=False)  # fmt: skip
    m = same["scenes"][0]["methods"]
    np.testing.assert_allclose(m[CALIBRATED]["risk"], m["full"]["risk"], atol=1e-6)
    safe = bundle.risk_lut.__class__(
        bundle.risk_lut.p_safe * 0 + 1.0, bundle.risk_lut.reason, bundle.risk_lut.names,
        bundle.risk_lut.reasons,
    )  # fmt: skip
    other = value_protocol(bundle, world, ValueProtocol(scenes=1), calibrated=safe,
                           progress=False)["scenes"][0]["methods"]  # fmt: skip
    assert other["full"]["risk"] == m["full"]["risk"]
    # every pair safe by the prior: only the likelihood's distance term is left
    assert max(other[CALIBRATED]["risk"]) < max(m["full"]["risk"])
    assert other["prior only, calibrated"]["risk"] == pytest.approx([0.0] * 5, abs=1e-6)
    assert CALIBRATED not in value_protocol(bundle, world, ValueProtocol(scenes=1),
                                            progress=False)["methods"]  # fmt: skip

"""The closed-loop protocol: the moving object's timing, the pace every method keeps, the
raters' view of the moving object, and a quick run written as part of the evaluation."""

import csv
import dataclasses
import io
import json

import numpy as np
import pytest

from jaxrisk.cli import main
from jaxrisk.evaluate import closed_loop
from jaxrisk.evaluate.closed_loop import (
    ClosedLoopProtocol,
    add_mover,
    mover_metrics,
)
from jaxrisk.evaluate.scenes import trajectory_scene
from jaxrisk.plan.imagined import paced
from jaxrisk.world.sim import Box, World, WorldConfig


@pytest.fixture(scope="module")
def world():
    return World(WorldConfig())


def test_the_mover_crosses_the_straight_carry_where_it_would_be(world):
    protocol = ClosedLoopProtocol()
    for i in range(3):
        scene = trajectory_scene(world, i)
        mover, velocity = add_mover(world, scene, protocol, np.random.default_rng(i))
        line = scene.place - scene.pick
        meet = 0.5 * np.linalg.norm(line) / protocol.step
        np.testing.assert_allclose(mover.center + meet * velocity, scene.pick + 0.5 * line)
        assert np.isclose(np.linalg.norm(velocity), protocol.mover_speed)
        assert abs(np.dot(velocity, line)) < 1e-9  # across the line
        assert world.hazard[scene.boxes[scene.held].category, mover.category] >= 0.5


def test_paced_paths_move_one_step_per_time_step_and_wait_at_the_end():
    path = np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 1.0], [0.1, 0.05, 1.0]])
    got = paced(path, 0.03, 8)
    steps = np.linalg.norm(np.diff(got[:, :2], axis=0), axis=-1)
    np.testing.assert_allclose(steps[:3], 0.03, atol=1e-12)  # 0.15 m of path: 5 steps,
    assert steps[3] < 0.03  # the chord across the corner shorter than the arc
    np.testing.assert_allclose(got[5:], np.repeat(path[-1:], 4, 0))
    assert np.allclose(got[:, 2], 1.0)


def test_the_moving_object_is_judged_at_the_same_instant(world):
    h, m = np.argwhere(world.hazard >= 0.5)[0]
    held = Box(int(h), np.zeros(2), np.array([0.06, 0.06, 0.1]))
    mover = Box(int(m), np.array([0.3, -0.3]), np.array([0.08, 0.08, 0.1]))
    z = world.cfg.camera_height - 0.1
    velocity = np.array([0.0, 0.03])  # at (0.3, 0) after 10 steps
    through = np.c_[np.linspace(0, 0.6, 21)[:, None] * [1, 0], np.full(21, z)]  # there at 10
    hit = mover_metrics(world, held, mover, velocity, through)
    assert hit["collision"] and hit["closest_m"] < 0.01
    # at 0–1 cm of a wanted ≥ 8 cm: nearly the whole hazard
    assert 0.85 * world.hazard[h, m] <= hit["hazard_cost"] <= world.hazard[h, m]
    late = np.c_[np.linspace(0, 0.6, 21)[:, None] * [1, 0] * 0.5, np.full(21, z)]  # 0.3 at 20
    miss = mover_metrics(world, held, mover, velocity, late)
    assert not miss["collision"]  # the same line, but the object has gone by then
    assert miss["closest_m"] > 0.1 and miss["hazard_cost"] < hit["hazard_cost"]


@pytest.mark.slow  # the imagined planner and the map planner compiled, one scene both ways
def test_a_quick_closed_loop_is_part_of_the_evaluation(tmp_path, capsys, monkeypatch):
    def aside(world, i, stream=1, **kw):  # the held box's centre off the pick, as it can be
        scene = trajectory_scene(world, i, stream, **kw)
        box = scene.boxes[scene.held]
        scene.boxes[scene.held] = dataclasses.replace(box, center=box.center + [0.0, 0.05])
        return scene

    monkeypatch.setattr(closed_loop, "trajectory_scene", aside)
    out = tmp_path / "eval"
    argv = ["evaluate", "--quick", "--value-scenes", "0", "--trajectory-scenes", "0",
            "--closed-loop-scenes", "1", "--out", str(out), "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    closed = summary["closed_loop"]
    assert "value" not in summary and "trajectory" not in summary
    assert set(closed["kinds"]) == {"static", "moving"}
    rows = list(csv.DictReader(io.StringIO((out / "closed_loop.csv").read_text())))
    assert len(rows) == 2 * 3  # two kinds × three methods
    by = {(r["kind"], r["method"]): r for r in rows}
    assert by[("moving", "straight")]["mover_collision"] == "True"  # by construction
    assert by[("static", "imagined")]["dtw_cm"] and not by[("moving", "imagined")]["dtw_cm"]
    assert float(by[("static", "imagined")]["replans_per_s"]) > 0
    for r in rows:
        assert np.isfinite(float(r["hazard_cost"])) and float(r["hazard_cost"]) >= 0
    for kind in ("static", "moving"):
        imagined = [s for s in closed["scenes"] if s["kind"] == kind][0]["methods"]["imagined"]
        steps = np.linalg.norm(np.diff(np.asarray(imagined["path"]), axis=0), axis=-1)
        assert steps.max() <= 0.03 + 5e-5  # the pace every method keeps (paths in 10 µm)
        methods = [s for s in closed["scenes"] if s["kind"] == kind][0]["methods"]
        starts = np.array([m["path"][0] for m in methods.values()])
        np.testing.assert_allclose(starts, np.broadcast_to(starts[0], starts.shape), atol=1e-4)
    report = (out / "report.md").read_text()
    assert "## Closed loop" in report and "static map" in report
    assert "Closed loop" in (out / "report.html").read_text()
    assert "collisions with the moving object" in capsys.readouterr().out


def test_closed_loop_options_are_checked(tmp_path, capsys):
    with pytest.raises(ValueError, match="ClosedLoopProtocol.step must be a number > 0"):
        ClosedLoopProtocol(step=0.0)
    with pytest.raises(ValueError, match="ClosedLoopProtocol.samples must be an int"):
        ClosedLoopProtocol(samples=0)
    with pytest.raises(ValueError, match="ClosedLoopProtocol.follow must be a bool, got 'yes'"):
        ClosedLoopProtocol(follow="yes")
    from jaxrisk.world.demo_loop import imagined_carry

    with pytest.raises(ValueError, match=r"follow=True\) goes along guide: pass guide="):
        imagined_carry(None, None, [], None, None, None, camera=None, problem=None,
                       planner=None, horizon=8, pace=0.03, steps=1, key=None, rng=None,
                       follow=True)  # fmt: skip
    out = str(tmp_path / "new")
    argv = ["evaluate", "--recordings", "x.npz", "--closed-loop-scenes", "2", "--out", out]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: --closed-loop-scenes runs in the synth")

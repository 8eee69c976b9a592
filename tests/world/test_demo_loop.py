"""``jaxrisk demo --world-model``: the closed loop past a moving object, written whole."""

import csv
import json

import cv2
import numpy as np
import pytest

from jaxrisk.cli import main
from jaxrisk.world.demo import GOAL
from jaxrisk.world.demo_loop import MOVER_SPEED, STEP, collided, loop_scene
from jaxrisk.world.sim import World


def test_the_moving_object_meets_the_point_asked_and_collisions_are_at_one_instant():
    world = World()
    boxes, velocity = loop_scene(world, np.array([0.1, 0.05]), 10)
    mover = boxes[-1]
    np.testing.assert_allclose(mover.center + 10 * velocity[-1], [0.1, 0.05], atol=1e-7)
    assert np.isclose(np.linalg.norm(velocity[-1]), MOVER_SPEED) and not velocity[:-1].any()
    there = np.array([[0.1 - STEP * (10 - t), 0.05] for t in range(16)])  # at 0.1 at step 10
    assert collided(boxes, velocity, there)
    assert not collided(boxes, velocity, there + [0.0, 0.3])  # the same timing, 30 cm aside


def test_frames_are_refused_with_the_world_model(tmp_path, capsys):
    out = tmp_path / "loop"
    assert main(["demo", "--world-model", "--frames", "6", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: --frames sets") and not out.exists()


@pytest.mark.slow  # the imagined planner, the map planner, both carries rendered and scored
def test_the_world_model_demo_writes_the_loop_as_one_set(tmp_path, capsys):
    out, rrd = tmp_path / "loop", str(tmp_path / "loop.rrd")
    assert main(["demo", "--world-model", "--out", str(out), "--rerun", rrd]) == 0
    names = {p.name for p in out.iterdir()}
    assert names == {"loop.mp4", "loop_frames.png", "loop_values.png", "loop_values.csv",
                     "summary.json"}  # fmt: skip
    summary = json.loads((out / "summary.json").read_text())
    imagined, static = summary["runs"]["imagined"], summary["runs"]["static map"]
    assert imagined["reached"] and not imagined["collided_with_moving_object"]
    assert static["collided_with_moving_object"]  # blind to the motion, by construction
    assert summary["replans_per_s"] > 0
    with open(out / "loop_values.csv") as f:
        rows = list(csv.DictReader(f))
    path = np.array([[float(r["x"]), float(r["y"])] for r in rows if r["method"] == "imagined"])
    assert np.linalg.norm(np.diff(path, axis=0), axis=-1).max() <= STEP + 1e-4
    assert np.linalg.norm(path[-1] - GOAL) <= 0.02 + 1e-4
    assert all(0.0 <= float(r["value"]) <= 1.0 for r in rows)
    video = cv2.VideoCapture(str(out / "loop.mp4"))
    assert int(video.get(cv2.CAP_PROP_FRAME_COUNT)) == len(path)
    video.release()
    from jaxrisk.readers.rerun_file import read_rrd

    got = read_rrd(rrd)
    values = got["/imagined/values/solo_cup"]
    want = [float(r["value"]) for r in rows if r["method"] == "imagined"]
    np.testing.assert_allclose([r["Scalars:scalars"][0] for r in values], want, atol=1e-6)
    assert len(got["/world/plans/solo_cup"][0]["LineStrips3D:strips"]) >= len(path) - 1
    assert "replans/s" in capsys.readouterr().out

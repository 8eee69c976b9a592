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


def test_a_followed_guide_is_paced_along_its_path(monkeypatch):
    """``imagined_carry(follow=True)``: the first plan's controls and every later one's are
    the guide's path from the start, one pace a step, then standing still at its end."""
    import jax

    import jaxrisk
    from jaxrisk.plan import MPPI, imagined_problem
    from jaxrisk.world import Box, Camera, demo_loop, world_model

    seen = {}

    def capture(planner, problem, params, x0, controls, key, act, steps, ahead=None):
        seen.update(controls=np.asarray(controls), ahead=ahead)
        return []

    monkeypatch.setattr(demo_loop, "receding_horizon", capture)
    world, bundle = World(), jaxrisk.default_bundle()
    cup = Box(world.names.index("solo cup"), np.array([-0.3, 0.0]), np.array([0.06, 0.06, 0.1]))
    camera = Camera.of(world)
    guide = np.array([[-0.2, 0.1], [0.3, 0.1]])  # from the start: 14.1 cm, then 50 cm

    def carry(path, follow):
        seen.clear()
        demo_loop.imagined_carry(
            world, bundle, [cup], np.zeros((1, 2), np.float32),
            jaxrisk.held_objects(bundle, names=["solo cup"]), np.array([0.3, 0.1]),
            camera=camera, problem=imagined_problem(world_model(camera)),
            planner=MPPI(samples=4), horizon=4, pace=0.03, steps=50,
            key=jax.random.key(0), rng=np.random.default_rng(0), guide=path, follow=follow,
        )  # fmt: skip
        return seen["controls"], seen["ahead"]

    controls, ahead = carry(guide, True)
    np.testing.assert_array_equal(controls, ahead[:4])
    positions = np.array([-0.3, 0.0]) + np.cumsum(ahead, 0)
    np.testing.assert_allclose(positions[-1], guide[-1], atol=1e-5)  # ends at the guide's end
    lengths = np.linalg.norm(ahead, axis=-1)
    moving = int(np.ceil((np.sqrt(0.02) + 0.5) / 0.03))  # 64.1 cm at 3 cm a step
    assert np.all(lengths <= 0.03 + 1e-6) and np.all(lengths[moving:] == 0)
    # a pace of arc length a step: only the step round the corner (a chord) and the last
    # are shorter
    short = np.flatnonzero(lengths[:moving] < 0.03 - 1e-6)
    assert short.tolist() == [4, moving - 1], short
    # every position on the guide's path: the corner is not cut
    x, y = positions[:, 0], positions[:, 1]
    on = np.where(x <= -0.2 + 1e-6, np.abs(y - (x + 0.3)), np.abs(y - 0.1))  # y = x + 0.3, then 0.1
    assert on.max() < 1e-5, on.max()
    same, none = carry(guide, False)
    np.testing.assert_array_equal(same, controls)
    assert none is None
    bad = guide.copy()
    bad[0, 1] = np.nan  # a corrupt guide: the straight line's start, nothing followed
    straight, none = carry(bad, True)
    assert none is None
    np.testing.assert_allclose(straight, np.tile([0.03 * 6 / np.sqrt(37), 0.03 / np.sqrt(37)],
                                                 (4, 1)), atol=1e-6)  # fmt: skip

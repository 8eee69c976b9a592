"""``jaxrisk plan`` end to end on a rendered scene: every file written and parsed back,
and every user error a single ``error:`` line with exit code 2."""

import csv
import json
import os

import cv2
import numpy as np
import pytest

from jaxrisk.cli import main
from jaxrisk.world import demo
from jaxrisk.world.demo_plan import scene_observation
from jaxrisk.world.sim import World, WorldConfig
from jaxrisk.writers.ply import read_ply

HORIZON = 8
SMALL = ["--samples", "32", "--iterations", "3", "--horizon", str(HORIZON)]


@pytest.fixture(scope="module")
def observation(tmp_path_factory):
    world = World(WorldConfig())  # the default bundle's world: c = 64, 96 × 128
    obs = scene_observation(world, demo.table_scene(world), np.random.default_rng(0))
    path = tmp_path_factory.mktemp("obs") / "scene.npz"
    np.savez(path, **obs)
    z = demo.carry_z(world)
    return str(path), [-0.35, 0.0, z], [0.35, 0.0, z]


def args(observation, out, *extra):
    path, start, goal = observation
    return [
        "plan",
        "--input",
        path,
        "--start",
        *map(str, start),
        "--goal",
        *map(str, goal),
        "--out",
        str(out),
        *SMALL,
        *extra,
    ]


@pytest.fixture(scope="module")
def single_plan(observation, tmp_path_factory):
    """One plan with the α-clearance, written once for the module."""
    out = tmp_path_factory.mktemp("single") / "plan"
    assert main(args(observation, out, "--alpha", "0.1")) == 0
    return out


@pytest.mark.slow
def test_plan_writes_every_file_and_they_parse_back(observation, single_plan, capsys):
    out = single_plan
    assert sorted(os.listdir(out)) == ["map", "plan.csv", "plan.json", "plan.png"]
    doc = json.loads((out / "plan.json").read_text())
    assert doc["planner"]["name"] == "mppi" and doc["planner"]["samples"] == 32
    assert doc["horizon"] == HORIZON and doc["alpha"] == 0.1 and doc["map"]["points"] > 0
    assert doc["map"]["matmul_dtype"] == "float32"
    steps = doc["plan"]["steps"]
    assert len(steps) == HORIZON + 1 and steps[0]["position"] == pytest.approx(doc["start"])
    assert doc["plan"]["goal_miss"] < 0.02
    assert doc["plan"]["risk"] <= doc["straight_line"]["risk"] + 1e-6
    assert "min_clearance" in doc["plan"] and "clearance" in steps[1]
    with open(out / "plan.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == HORIZON + 1 and set(rows[0]) >= {"step", "x", "y", "z", "risk"}
    np.testing.assert_allclose(
        [float(rows[-1][k]) for k in "xyz"], steps[-1]["position"], atol=1e-5
    )
    img = cv2.imread(str(out / "plan.png"))
    assert img is not None and img.shape[0] > 100 and img.std() > 0
    points = read_ply(out / "map" / "points.ply")
    assert len(points.vertex["x"]) == doc["map"]["points"]
    assert len(read_ply(out / "map" / "buffers.ply").vertex["x"]) > 0
    # a second run replaces the output set whole
    capsys.readouterr()
    assert main(args(observation, out, "--seed", "1")) == 0
    assert json.loads((out / "plan.json").read_text())["seed"] == 1
    assert "plan risk" in capsys.readouterr().out


@pytest.mark.slow
@pytest.mark.parametrize(
    "change, match",
    [
        (dict(start=[5.0, 0.0, 0.8]), "start [5.0, 0.0, 0.8] is outside the map's bounds"),
        (dict(goal=[0.3, "nan", 0.8]), "goal must be finite"),
        (dict(path="missing.npz"), "no observation at"),
        (dict(extra=["--samples", "1"]), "MPPI.samples must be an int ≥ 2, got 1"),
        (dict(extra=["--held", "lapptop"]), "close matches: ['laptop'"),
        (dict(extra=["--alpha", "2"]), "alpha must be in (0, 1)"),
        (dict(extra=["--frame", "3"]), "--frame must be in [0, 1), got 3"),
        (dict(extra=["--costmap", "0.05", "--alpha", "0.1"]), "--costmap: the α-balls"),
    ],
)
def test_user_errors_are_one_line(observation, tmp_path, capsys, change, match):
    path, start, goal = observation
    obs = (change.get("path", path), change.get("start", start), change.get("goal", goal))
    assert main(args(obs, tmp_path / "out", *change.get("extra", []))) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and len(err.splitlines()) == 1 and match in err
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_a_directory_with_other_files_is_never_replaced(observation, tmp_path, capsys):
    keep = tmp_path / "mine"
    keep.mkdir()
    (keep / "notes.txt").write_text("precious")
    assert main(args(observation, keep)) == 2
    assert "not a jaxrisk plan output" in capsys.readouterr().err
    assert (keep / "notes.txt").read_text() == "precious"


@pytest.mark.slow
def test_an_observation_without_features_is_named(tmp_path, capsys):
    bad = tmp_path / "bad.npz"
    np.savez(bad, depth=np.ones((4, 4)), intrinsics=np.ones(4), features=np.ones((2, 2)))
    code = main(
        [
            "plan",
            "--input",
            str(bad),
            "--start",
            "0",
            "0",
            "1",
            "--goal",
            "0",
            "0",
            "1",
            "--out",
            str(tmp_path / "o"),
        ]
    )
    assert code == 2
    assert "features must be [t, h, w, c]" in capsys.readouterr().err


@pytest.mark.slow
def test_an_observation_with_poses_uses_every_frame(observation, single_plan, tmp_path, capsys):
    """Two views with camera-to-world poses: the map holds both frames' points."""
    path, start, goal = observation
    with np.load(path) as f:
        obs = {k: f[k] for k in f.files}
    poses = np.stack([np.eye(4), np.eye(4)]).astype(np.float32)
    poses[1, :3, 3] = [0.05, 0.0, 0.0]  # the second view 5 cm to the right
    two = dict(
        features=np.concatenate([obs["features"]] * 2),
        depth=np.concatenate([obs["depth"]] * 2),
        intrinsics=obs["intrinsics"],
        poses=poses,
    )
    multi = tmp_path / "two_views.npz"
    np.savez(multi, **two)
    out = tmp_path / "plan"
    rrd = tmp_path / "plan.rrd"
    assert main(args((str(multi), start, goal), out, "--rerun", str(rrd))) == 0
    doc = json.loads((out / "plan.json").read_text())
    assert doc["map"]["frames"] == 2
    _check_rerun(rrd, out, doc, poses)
    single = tmp_path / "single"
    assert main(args(observation, single)) == 0
    assert (
        doc["map"]["points"] == 2 * json.loads((single / "plan.json").read_text())["map"]["points"]
    )
    assert main(args((str(multi), start, goal), tmp_path / "x", "--frame", "0")) == 2
    assert "this one has poses" in capsys.readouterr().err


@pytest.mark.slow
def test_ctrl_c_is_one_line_and_leaves_no_output(observation, tmp_path, capsys, monkeypatch):
    import jaxrisk.plan.paths as paths

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(paths, "plan_path", interrupted)
    assert main(args(observation, tmp_path / "out")) == 130
    assert capsys.readouterr().err.strip() == "error: interrupted"
    assert os.listdir(tmp_path) == []


@pytest.mark.slow
@pytest.mark.parametrize("dtype", ["float32", "bfloat16"])
def test_matmul_dtype_is_one_switch_for_both_networks(dtype, tmp_path):
    from jaxrisk.cli import parser
    from jaxrisk.cli.models import config_from_args

    common = ["--out", str(tmp_path), "--matmul-dtype", dtype]
    score = parser().parse_args(["score", "--input", "x", "--backbone", "b", *common])
    batch = parser().parse_args(["batch", "--manifest", "m", "--backbone", "b", *common])
    for args in (score, batch):
        assert config_from_args(args, images=False).matmul_dtype == dtype
    ends = ["--start", "0", "0", "1", "--goal", "1", "0", "1"]
    plan = parser().parse_args(["plan", "--input", "x", *ends, *common])
    assert plan.matmul_dtype == dtype


@pytest.mark.slow
def test_a_bfloat16_plan_records_its_precision(
    observation, single_plan, tmp_path, monkeypatch, capsys
):
    from jaxrisk.core import hardware

    monkeypatch.setattr(hardware, "native_bfloat16", lambda: False)  # an emulating CPU
    out = tmp_path / "plan"
    assert main(args(observation, out, "--alpha", "0.1", "--matmul-dtype", "bfloat16")) == 0
    warned = [x for x in capsys.readouterr().err.splitlines() if x.startswith("warning:")]
    assert len(warned) == 1 and "bfloat16 matmul units" in warned[0], warned
    doc = json.loads((out / "plan.json").read_text())
    ref = json.loads((single_plan / "plan.json").read_text())
    assert doc["map"]["matmul_dtype"] == "bfloat16"
    assert doc["map"]["points"] == ref["map"]["points"]
    assert doc["straight_line"]["risk"] == pytest.approx(ref["straight_line"]["risk"], abs=5e-3)
    assert doc["plan"]["risk"] <= doc["straight_line"]["risk"] + 1e-6


@pytest.mark.slow
def test_the_corridor_planner_writes_a_certified_curve(observation, tmp_path, capsys):
    out, rrd = tmp_path / "corridor", tmp_path / "corridor.rrd"
    argv = args(observation, out, "--planner", "corridor", "--pieces", "8", "--rerun", str(rrd))
    assert main(argv) == 0
    assert "certified outside the α = 0.1 balls" in capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir()) == [
        "corridor.ply", "curve.ply", "map", "plan.csv", "plan.json", "plan.png",
    ]  # fmt: skip
    doc = json.loads((out / "plan.json").read_text())
    cert = doc["corridor"]
    assert cert["certified"] and cert["clearance_bound_m"] >= 0 and cert["pieces"] == 8
    assert cert["clearance_sampled_m"] >= cert["clearance_bound_m"] - 1e-9
    rows = (out / "plan.csv").read_text().splitlines()
    assert rows[0] == "time_s,x,y,z,vx,vy,vz,ax,ay,az,clearance"
    table = np.array([[float(v) for v in r.split(",")] for r in rows[1:]])
    np.testing.assert_allclose(np.diff(table[:-1, 0]), cert["dt_s"], atol=1e-6)
    np.testing.assert_allclose(table[0, 1:4], observation[1], atol=1e-5)
    np.testing.assert_allclose(table[-1, 1:4], observation[2], atol=1e-5)
    assert table[:, 10].min() >= -1e-6  # every sample outside every ball
    corridor = read_ply(out / "corridor.ply")
    assert len(corridor.vertex["x"]) > 0 and corridor.faces.shape[1] == 3
    assert len(read_ply(out / "curve.ply").vertex["x"]) == len(rows) - 1
    from jaxrisk.readers.rerun_file import read_rrd

    strip = read_rrd(rrd)["/world/plan/solo_cup"][0]["LineStrips3D:strips"][0]
    np.testing.assert_allclose(strip, table[:, 1:4], atol=1e-5)  # the curve as plan.csv has it


@pytest.mark.slow
def test_the_corridor_planner_names_a_start_inside_a_ball(observation, tmp_path, capsys):
    path, start, goal = observation
    inside = [0.02, -0.02, start[2] + 0.1]  # under the cup's path: the laptop's ball
    argv = args((path, inside, goal), tmp_path / "c", "--planner", "corridor", "--pieces", "8")
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is inside the α-ball of point" in err[0], err
    assert main([*argv, "--snap"]) == 0
    assert json.loads((tmp_path / "c" / "plan.json").read_text())["corridor"]["notes"]


@pytest.mark.slow
def test_a_plan_on_the_costmap_is_reranked_on_the_map_and_exported(observation, tmp_path, capsys):
    out = tmp_path / "plan"
    assert main(args(observation, out, "--costmap", "0.05")) == 0
    printed = capsys.readouterr().out
    assert "costmap: " in printed and "re-ranked on the exact map" in printed
    assert sorted(os.listdir(out)) == ["costmap", "map", "plan.csv", "plan.json", "plan.png"]
    assert sorted(os.listdir(out / "costmap")) == [
        "costmap.npz", "solo_cup.pgm", "solo_cup.png", "solo_cup.yaml",
    ]  # fmt: skip
    doc = json.loads((out / "plan.json").read_text())
    assert doc["costmap"]["resolution"] == 0.05 and doc["seconds"]["costmap"] > 0
    assert doc["plan"]["risk"] <= doc["straight_line"]["risk"] + 0.01  # exact-map risks
    with np.load(out / "costmap" / "costmap.npz") as f:
        assert f["values"].shape == (1, *doc["costmap"]["nodes"]) and str(f["frame"]) == "camera"
    yaml = (out / "costmap" / "solo_cup.yaml").read_text()
    assert "image: solo_cup.pgm" in yaml and "resolution: 0.05" in yaml


def _check_rerun(rrd, out, doc, poses) -> None:
    """The plan's Rerun log read back: both views placed by their poses, the map's points,
    the plan and its values as plan.csv has them, the straight line, MPPI's samples."""
    from jaxrisk.readers.rerun_file import read_rrd

    got = read_rrd(rrd)
    placed = got["/observation"]
    assert [r["frame"] for r in placed] == [0, 1]
    np.testing.assert_allclose(placed[1]["Transform3D:translation"][0], poses[1, :3, 3], atol=1e-6)
    assert len(got["/observation/camera/depth"]) == 2
    points = got["/world/map/solo_cup"][0]["Points3D:positions"]
    assert len(points) == doc["map"]["points"]
    with open(out / "plan.csv") as f:
        rows = list(csv.DictReader(f))
    strip = got["/world/plan/solo_cup"][0]["LineStrips3D:strips"][0]
    np.testing.assert_allclose(strip, [[float(r[k]) for k in "xyz"] for r in rows], atol=1e-5)
    values = got["/world/plan/solo_cup/risk"]
    assert [r["step"] for r in values] == [int(r["step"]) for r in rows if r["risk"]]
    np.testing.assert_allclose(
        [r["Scalars:scalars"][0] for r in values], [float(r["risk"]) for r in rows], atol=1e-5
    )
    assert len(got["/world/line/solo_cup"][0]["LineStrips3D:strips"][0]) == HORIZON + 1
    samples = got["/world/samples/solo_cup"][0]
    assert len(samples["LineStrips3D:strips"]) == len(samples["LineStrips3D:colors"]) == 32

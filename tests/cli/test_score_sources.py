"""``jaxrisk score --input <authors' folder | video | bag | ...>`` end to end, in-process."""

import csv
import json
import os

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("transformers")
pytest.importorskip("rosbags")

from jaxrisk import RiskFieldConfig, random_bundle, save_bundle  # noqa: E402
from jaxrisk.cli import main  # noqa: E402
from tests import sources_fixtures as fx  # noqa: E402
from tests.conftest import CATEGORIES  # noqa: E402
from tests.torch_helpers import tiny_dinov3  # noqa: E402


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    root = str(tmp_path_factory.mktemp("cli_sources"))
    tiny_dinov3(0, perturb=0.0).save_pretrained(os.path.join(root, "dino"))
    save_bundle(
        os.path.join(root, "bundle"), random_bundle(RiskFieldConfig.tiny(), CATEGORIES, seed=2)
    )
    f = fx.frames()
    p = dict(folder=fx.authors_folder(root, f))
    p["video"], p["video_depth"] = fx.video(root, f)
    p["npz"], p["dir"] = fx.project(root, f)
    p["bag"] = fx.bag(root, f)
    with open(os.path.join(root, "cup.csv"), "w") as fh:
        fh.write("frame,x,y,z\n" + "".join(f"{i},0.0,0.0,{0.5 + 0.1 * i}\n" for i in range(fx.T)))
    base = [
        "score",
        "--backbone",
        os.path.join(root, "dino"),
        "--bundle",
        os.path.join(root, "bundle"),
    ]
    return root, p, base


def _rows(out):
    with open(os.path.join(out, "values.csv")) as fh:
        return list(csv.DictReader(fh))


@pytest.mark.slow
def test_authors_folder_bag_and_project(env, capsys):
    root, p, base = env
    out = os.path.join(root, "out")
    argv = [*base, "--distance", "depth", "--chunk", "3", "--out", out, "--fps", "10"]
    inputs = [p["folder"], p["dir"], p["bag"]]
    for path in inputs:
        argv += ["--input", path]
    argv += ["--held", "solo cup", "--held", "solo cup"]
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert "authors-folder, 4 frames" in captured.err and "frames/s" in captured.out
    rows = _rows(out)
    names = ["scene", "rec_dir", "bag"]
    assert [r["recording"] for r in rows[::2]][:4] == ["scene"] * 4
    assert {r["held"] for r in rows} == {"solo cup", "solo cup-2"}  # unique keys
    frames = [r["frame"] for r in rows if r["recording"] == "scene" and r["held"] == "solo cup"]
    assert frames == [str(fx.FIRST + i) for i in range(fx.T)]  # the files' own numbers
    assert [r["time_s"] for r in rows[:2]] == ["10.000000"] * 2
    assert all(np.isfinite(float(r["risk"])) for r in rows)
    ranking = json.loads(open(os.path.join(out, "ranking.json")).read())
    assert set(ranking) == {"solo cup", "solo cup-2"}
    assert sorted(e["recording"] for e in ranking["solo cup"]) == sorted(names)
    assert sum(r["recording"] == "bag" for r in rows) == 2 * (fx.T - 1)  # one dropped


@pytest.mark.slow
def test_video_euclidean_with_a_trajectory_file(env, capsys):
    root, p, base = env
    out = os.path.join(root, "out_video")
    k = ",".join(str(x) for x in fx.K)
    argv = [*base, "--input", p["video"], "--depth", p["video_depth"], "--intrinsics", k]
    argv += ["--held-trajectory", os.path.join(root, "cup.csv"), "--out", out]
    assert main(argv) == 0
    rows = _rows(out)
    assert len(rows) == fx.T and all(r["valid"] == "1" for r in rows)
    assert [r["time_s"] for r in rows] == [f"{i / 10:.6f}" for i in range(fx.T)]
    # chunking does not change the values
    assert main([*argv[:-1], out + "_c1", "--chunk", "1"]) == 0
    again = _rows(out + "_c1")
    np.testing.assert_allclose(
        [float(r["risk"]) for r in again], [float(r["risk"]) for r in rows], atol=1e-5
    )
    capsys.readouterr()


@pytest.mark.slow
def test_errors_are_one_line(env, capsys):
    root, p, base = env
    out = os.path.join(root, "out_err")
    video = ["--input", p["video"], "--depth", p["video_depth"]]
    cases = [
        (["--input", p["folder"]], "no held-object positions"),
        (["--input", p["video"], "--distance", "depth"], "no depth"),
        (["--input", p["folder"], "--depth", p["video_depth"]], "--depth DIR is for videos"),
        ([*video, "--intrinsics", "1,2,3"], "expected [fx, fy, cx, cy]"),
        (["--input", p["folder"], "--held-trajectory", p["video"]], "expected columns"),
        (["--input", os.path.join(root, "nope")], "no recording at"),
    ]
    cases = [([*base, *argv, "--out", out], message) for argv, message in cases]
    cases.append((["score", "--input", p["folder"], "--out", out], "give --backbone"))
    for argv, message in cases:
        assert main(argv) == 2, message
        err = capsys.readouterr().err
        last = err.strip().splitlines()[-1]
        assert err.count("error:") == 1 and last.startswith("error:") and message in last, err
    assert not os.path.exists(out)


@pytest.mark.slow
def test_help_lists_every_command(capsys):
    with pytest.raises(SystemExit):
        main(["score", "--help"])
    text = capsys.readouterr().out
    assert "--held-trajectory" in text and "examples:" in text and "default: 16" in text


@pytest.mark.slow
def test_pictures_video_and_point_clouds(env, capsys):
    import cv2

    from jaxrisk.writers.ply import read_ply

    root, p, base = env
    out = os.path.join(root, "out_pictures")
    old = os.umask(0o022)
    try:
        argv = [*base, "--input", p["folder"], "--input", p["bag"], "--distance", "depth"]
        argv += ["--pictures", "--video", "--ply", "101", "--fps", "10", "--out", out]
        assert main(argv) == 0
    finally:
        os.umask(old)
    capsys.readouterr()
    frames = os.path.join(out, "frames", "scene")
    for kind in ("risk", "overlay", "reason"):
        img = cv2.imread(os.path.join(frames, "solo_cup", f"000101_{kind}.png"))
        assert img.shape[0] >= 240 and img.shape[1] > img.shape[0]  # enlarged, with a key
    assert len(os.listdir(os.path.join(frames, "solo_cup"))) == 3 * fx.T
    assert os.path.isfile(os.path.join(frames, "000103_category.png"))
    for rec, n in (("scene", fx.T), ("bag", fx.T - 1)):
        cap = cv2.VideoCapture(os.path.join(out, "video", f"{rec}__solo_cup.mp4"))
        count = 0
        while cap.read()[0]:
            count += 1
        assert count == n
    cloud = read_ply(os.path.join(out, "ply", "scene_000101.ply"))
    valid = np.isfinite(fx.expected_depth(fx.frames())[1]).sum()
    assert list(cloud.vertex) == ["x", "y", "z", "red", "green", "blue", "risk_0"]
    assert len(cloud.vertex["x"]) == valid and np.isfinite(cloud.vertex["risk_0"]).all()
    assert os.path.isfile(os.path.join(out, "values_solo_cup.png"))
    run = json.load(open(os.path.join(out, "run.json")))
    assert run["recordings"][1]["dropped"] == 1 and "time" in run["recordings"][0]["conventions"]
    for folder, _, files in os.walk(out):
        for name in files:
            assert os.stat(os.path.join(folder, name)).st_mode & 0o777 == 0o644, name
    # a second run replaces the set whole; a directory of other files is refused
    open(os.path.join(out, "stale.txt"), "w").close()
    assert main([*base, "--input", p["folder"], "--distance", "depth", "--out", out]) == 0
    assert not os.path.exists(os.path.join(out, "stale.txt"))
    assert not os.path.exists(os.path.join(out, "frames"))
    other = os.path.join(root, "not_scores")
    os.makedirs(other)
    open(os.path.join(other, "thesis.tex"), "w").close()
    assert main([*base, "--input", p["folder"], "--distance", "depth", "--out", other]) == 2
    assert "not a jaxrisk score output" in capsys.readouterr().err


@pytest.mark.slow
def test_held_pose_stream_and_automatic_reference_mask(env, capsys):
    import cv2

    root, p, base = env
    camera = os.path.join(root, "camera.json")
    with open(camera, "w") as fh:
        json.dump({"T_world_camera": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, -1], [0, 0, 0, 1]]}, fh)
    ref = np.full((32, 32, 3), 255, np.uint8)
    ref[8:24, 8:24] = (40, 160, 90)
    cv2.imwrite(os.path.join(root, "cup_ref.png"), ref)
    out = os.path.join(root, "out_pose")
    argv = [*base, "--input", p["bag"], "--held-pose", "/mocap/cup", "--camera-pose", camera]
    argv += ["--held-image", os.path.join(root, "cup_ref.png"), "--out", out]
    assert main(argv) == 0
    rows = _rows(out)
    assert len(rows) == fx.T - 1 and all(r["valid"] == "1" for r in rows)
    capsys.readouterr()
    assert main([*argv[:-2], "--out", out, "--held-pose", "/mocap/cup"]) == 2
    assert "one --held-pose per --input" in capsys.readouterr().err


@pytest.mark.slow
def test_a_dataset_root_and_several_paths_in_one_input(env, tmp_path):
    root, p, base = env
    dataset = tmp_path / "dataset"
    for scene in ("scene_a", "scene_b"):
        os.makedirs(dataset / scene)
        os.rename(fx.authors_folder(str(dataset / scene), fx.frames()), dataset / scene / "take")
    out = str(tmp_path / "out")
    argv = [*base, "--distance", "depth", "--fps", "10", "--out", out]
    assert main([*argv, "--input", str(dataset), p["dir"]]) == 0  # a root and a recording
    names = {r["recording"] for r in _rows(out)}
    assert names == {"scene_a/take", "scene_b/take", "rec_dir"}
    ranking = json.loads(open(os.path.join(out, "ranking.json")).read())
    assert {e["recording"] for e in ranking["solo cup"]} == names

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
    cases.append((["score", "--input", p["folder"], "--out", out], "need --backbone"))
    for argv, message in cases:
        assert main(argv) == 2, message
        err = capsys.readouterr().err
        last = err.strip().splitlines()[-1]
        assert err.count("error:") == 1 and last.startswith("error:") and message in last, err
    assert not os.path.exists(out)


def test_help_lists_every_command(capsys):
    with pytest.raises(SystemExit):
        main(["score", "--help"])
    text = capsys.readouterr().out
    assert "--held-trajectory" in text and "examples:" in text and "default: 16" in text

"""``jaxrisk batch`` without ``--backbone``: recordings that carry their own feature grids,
scored on them; a recording without one refused up front, by name."""

import csv
import json
import os

import numpy as np
import pytest

from jaxrisk.cli import main
from jaxrisk.readers.recording import read_directory, read_npz
from jaxrisk.writers.recording import write_directory, write_npz
from tests import batch_fixtures as fx

GRID = (3, 4, 32)  # h, w, c of the feature grids (the tiny bundle's c = 32)


def _with_grid(path: str, frames: int, seed: int) -> str:
    fx.recording(path, frames, seed)
    rec = read_npz(path)
    rng = np.random.default_rng(seed)
    rec.feature_grid = rng.normal(size=(frames, *GRID)).astype(np.float32)
    write_npz(path, rec)
    return path


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = str(tmp_path_factory.mktemp("features"))
    bundle = fx.bundle(os.path.join(root, "B"))
    a = _with_grid(os.path.join(root, "a.npz"), 5, 1)
    b = _with_grid(os.path.join(root, "b.npz"), 3, 2)
    folder = os.path.join(root, "c")
    write_directory(folder, read_npz(_with_grid(os.path.join(root, "c.npz"), 4, 3)))
    plain = fx.recording(os.path.join(root, "plain.npz"), 3, 4)
    return root, bundle, [a, b, folder], plain


def _manifest(root: str, name: str, paths: list[str]) -> str:
    path = os.path.join(root, name)
    with open(path, "w") as f:
        f.write("\n".join(paths) + "\n")
    return path


def _reference(bundle_path: str, path: str) -> np.ndarray:
    """The recording scored whole, in one call of the feature scorer: ``[t, 2]``."""
    from jaxrisk.core.config import ScoreConfig
    from jaxrisk.core.inputs import held_objects
    from jaxrisk.core.scorer import Scorer
    from jaxrisk.storage.bundles import load_bundle

    rec = read_directory(path) if os.path.isdir(path) else read_npz(path)  # as stored
    scorer = Scorer(load_bundle(bundle_path), ScoreConfig("depth"))
    held = held_objects(scorer.bundle, names=["solo cup", "knife"])
    depth = np.where(rec.depth > 0, rec.depth, np.nan)
    result = scorer(rec.feature_grid[None], depth[None], held)
    return np.asarray(result.frame_values)[0]


@pytest.mark.slow
def test_batch_scores_the_recordings_own_feature_grids(dataset, tmp_path, capsys):
    _, bundle, paths, _ = dataset
    manifest = _manifest(str(tmp_path), "m.txt", paths)
    out = str(tmp_path / "out")
    argv = ["batch", "--manifest", manifest, "--bundle", bundle, "--distance", "depth",
            "--held", "solo cup", "--held", "knife", "--chunk", "2", "--out", out,
            "--log-json", "--rerun", str(tmp_path / "job.rrd")]  # fmt: skip
    assert main(argv) == 0
    records = [json.loads(line) for line in capsys.readouterr().err.splitlines()]  # JSON only
    done = [r for r in records if "recording" in r]
    assert [r["recording"] for r in done] == ["a", "b", "c"]
    assert [r["frames"] for r in done] == [5, 3, 4] and done[-1]["done"] == done[-1]["todo"] == 3
    assert all(r["logger"] == "jaxrisk.jobs" and r["frames_per_s"] > 0 for r in done)
    with open(os.path.join(out, "merged", "values.csv")) as f:
        rows = list(csv.DictReader(f))
    from jaxrisk.readers.rerun_file import read_rrd

    rerun = read_rrd(tmp_path / "job.rrd")  # every recording's log, merged
    for name, path in zip(["a", "b", "c"], paths, strict=True):
        want = _reference(bundle, path)
        mine = [r for r in rows if r["recording"] == name]
        got = np.array([float(r["risk"]) for r in mine]).reshape(want.shape)
        np.testing.assert_allclose(got, want, atol=2e-6)
        record = json.loads((tmp_path / "out" / "recordings" / name / "record.json").read_text())
        assert "rerun.rrd" in record["outputs"]  # hashed like every output
        logged = rerun[f"/{name}/values/knife"]
        assert [r["frame"] for r in logged] == list(range(len(want)))
        np.testing.assert_allclose([r["Scalars:scalars"][0] for r in logged], want[:, 1], atol=2e-6)
    with open(os.path.join(out, "job.json")) as f:
        settings = json.load(f)["settings"]
    assert settings["backbone"] is None and "feature grids" in settings["inputs"]


@pytest.mark.slow
def test_a_recording_without_features_is_named_before_anything_runs(dataset, tmp_path, capsys):
    root, bundle, paths, plain = dataset
    manifest = _manifest(str(tmp_path), "m.txt", [paths[0], plain, paths[1]])
    out = str(tmp_path / "out")
    argv = ["batch", "--manifest", manifest, "--bundle", bundle, "--distance", "depth",
            "--out", out]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:")
    assert "'plain'" in err[0] and "no feature grid" in err[0] and "--backbone" in err[0]
    assert not os.path.exists(out)
    picture = str(tmp_path / "held.png")
    argv = ["batch", "--manifest", manifest, "--held-image", picture, "--out", out]
    assert main(argv) == 2
    assert "--held-image needs --backbone" in capsys.readouterr().err


@pytest.mark.slow
def test_the_report_shows_the_ranking_curves_and_settings_in_a_browser(dataset, tmp_path):
    """report.html of a finished job, opened in headless chromium with the network off."""
    import re

    from jaxrisk.writers.pictures import hue
    from tests.browser import render, self_contained

    _, bundle, paths, _ = dataset
    manifest = _manifest(str(tmp_path), "m.txt", [*paths, str(tmp_path / "gone.npz")])
    bad = fx.recording(str(tmp_path / "gone.npz"), 2, 9)
    rec = read_npz(bad)
    rec.feature_grid = np.ones((2, 3, 4, 16), np.float32)  # c = 16, the bundle's is 32:
    write_npz(bad, rec)  # it fails when scored, and the others go on
    out = str(tmp_path / "out")
    argv = ["batch", "--manifest", manifest, "--bundle", bundle, "--distance", "depth",
            "--held", "solo cup", "--held", "knife", "--chunk", "2", "--out", out,
            "-q"]  # fmt: skip
    assert main(argv) == 1  # one failed
    page = os.path.join(out, "report.html")
    with open(page) as f:
        text = f.read()
    self_contained(text)
    dom, shot = render(page, tmp_path / "browser")
    assert 'data-ready="1"' in dom  # the page's script ran
    assert "3 of 4 recordings finished" in dom and "1 failed" in dom
    for held in ("solo cup", "knife"):
        table = dom.split(f"held: {held} — safest first")[1].split("</table>")[0]
        ranked = re.findall(r"<td>(a|b|c)</td>", table)
        assert sorted(ranked) == ["a", "b", "c"]
        risks = [float(x) for x in re.findall(r'data-value="([0-9.e-]+)">0\.', table)]
        assert risks == sorted(risks) and len(risks) == 3  # safest first
    assert dom.count('class="curve"') == 3 * 2  # a curve per recording and held object
    assert "gone" in dom.split("Failures")[-1] and "riskiest frames' risk images" in dom
    assert '"held_features"' in dom  # the settings
    # what the screenshot shows: the first two curve colours are on the page
    for k in (0, 1):
        colour = np.array(hue(k))
        assert (np.abs(shot.astype(int) - colour).sum(-1) < 40).sum() > 20, f"curve {k}"
    assert (shot.min(-1) < 128).mean() > 0.01  # text and tables, not a blank page
    os.remove(page)  # jaxrisk report rebuilds it from the folder alone
    assert main(["report", out]) == 0
    with open(page) as f:
        assert "3 of 4 recordings finished" in f.read()
    assert main(["report", str(tmp_path)]) == 2  # not a job folder: one error line


@pytest.mark.slow
def test_score_takes_recordings_with_feature_grids_without_a_backbone(dataset, tmp_path, capsys):
    root, bundle, paths, plain = dataset
    out = tmp_path / "scores"
    argv = ["score", "--input", *paths, "--bundle", bundle, "--distance", "depth",
            "--held", "solo cup", "--held", "knife", "--chunk", "2", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    assert "on the recordings' own feature grids" in capsys.readouterr().err
    with open(out / "values.csv") as f:
        rows = list(csv.DictReader(f))
    for name, path in zip(["a", "b", "c"], paths, strict=True):
        want = _reference(bundle, path)
        got = [float(r["risk"]) for r in rows if r["recording"] == name]
        np.testing.assert_allclose(np.reshape(got, want.shape), want, atol=2e-6)
    argv = ["score", "--input", paths[0], "--bundle", bundle, "--distance", "depth",
            "--chunk", "100000000", "--out", str(tmp_path / "big")]  # fmt: skip
    assert main(argv) == 2  # a chunk over the memory budget: one line, before any scoring
    err = capsys.readouterr().err.strip().splitlines()
    assert "--chunk 100000000 (a)" in err[-1] and "memory budget" in err[-1]
    assert not (tmp_path / "big").exists()
    # the documented form: one quoted pattern ending in .npz is the recordings it matches
    pattern = os.path.join(root, "[ab].npz")
    argv = ["score", "--input", pattern, "--bundle", bundle, "--distance", "depth",
            "--out", str(tmp_path / "pattern")]  # fmt: skip
    assert main(argv) == 0, capsys.readouterr().err
    with open(tmp_path / "pattern" / "values.csv") as f:
        assert {r["recording"] for r in csv.DictReader(f)} == {"a", "b"}
    argv = ["score", "--input", paths[0], plain, "--bundle", bundle, "--out", str(tmp_path / "x")]
    assert main(argv) == 2  # a recording without a feature grid: named, nothing written
    err = capsys.readouterr().err.strip().splitlines()  # the recordings described, then:
    assert [e for e in err if e.startswith("error:")] == err[-1:]
    assert "plain.npz: no feature grid" in err[-1]
    assert not (tmp_path / "x").exists()

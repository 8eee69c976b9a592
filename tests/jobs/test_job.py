"""The dataset job in one process: results equal to scoring each recording on its own,
failures isolated, reruns that skip what is done and redo what changed."""

import csv
import dataclasses
import json
import os
import shutil

import numpy as np
import pytest

from jaxrisk.backbone.model import DINOv3
from jaxrisk.backbone.rgbd import RGBDScorer
from jaxrisk.core.config import ScoreConfig
from jaxrisk.core.inputs import held_objects
from jaxrisk.jobs.job import BatchOptions, run_batch
from jaxrisk.jobs.manifest import read_manifest
from jaxrisk.jobs.stream import score_recordings
from jaxrisk.readers.sources import open_recording
from jaxrisk.storage.bundles import load_bundle
from tests import batch_fixtures as fx

LENGTHS = [5, 3, 7, 4]
OPTIONS = BatchOptions(chunk=4, loaders=2)


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    root = str(tmp_path_factory.mktemp("batch"))
    dino = DINOv3.from_pretrained(fx.tiny_checkpoint(os.path.join(root, "dino")))
    rgbd = RGBDScorer(dino, load_bundle(fx.bundle(os.path.join(root, "B"))), ScoreConfig("depth"))
    held = held_objects(rgbd.scorer.bundle, names=["solo cup", "knife"])
    return root, rgbd, held


def _job(root: str, corrupt=()) -> tuple[str, list]:
    os.makedirs(root, exist_ok=True)
    manifest = fx.dataset(root, LENGTHS, corrupt=corrupt)
    return os.path.join(root, "out"), read_manifest(manifest)


def _rows(path: str) -> list[dict]:
    with open(path) as f:
        return list(csv.DictReader(f))


def _quiet(line: str) -> None:
    pass


@pytest.mark.slow
def test_results_equal_scoring_each_recording_alone(env):
    root, rgbd, held = env
    out, entries = _job(os.path.join(root, "equal"))
    stats = run_batch(rgbd, held, entries, out, OPTIONS, log=_quiet)
    merged = stats["merged"]
    assert merged["finished"] == 4 and not merged["failed"] and not merged["missing"]
    rows = _rows(os.path.join(out, "merged", "values.csv"))
    assert len(rows) == sum(LENGTHS) * 2
    trajectories = _rows(os.path.join(out, "merged", "trajectories.csv"))
    for entry, t in zip(entries, LENGTHS, strict=True):
        alone = score_recordings(rgbd, [open_recording(entry.path)], held, chunk=3, progress=False)
        mine = [r for r in rows if r["recording"] == entry.name]
        assert [int(r["frame"]) for r in mine[::2]] == list(range(t))
        got = np.array([float(r["risk"]) for r in mine]).reshape(t, 2)
        np.testing.assert_allclose(got, alone.frame_values[0], atol=2e-6)
        traj = [float(r["risk"]) for r in trajectories if r["recording"] == entry.name]
        np.testing.assert_allclose(traj, alone.trajectory_values[0], atol=2e-6)
    ranking = json.load(open(os.path.join(out, "merged", "ranking.json")))
    for k, name in enumerate(["solo cup", "knife"]):
        risks = [e["risk"] for e in ranking[name]]
        assert risks == sorted(risks) and len(risks) == 4
        best = [float(r["risk"]) for r in trajectories if r["held"] == name]
        assert ranking[name][0]["risk"] == pytest.approx(min(best), abs=1e-6)
        del k
    summary = json.load(open(os.path.join(out, "merged", "summary.json")))
    assert summary["processes"][0]["scored"] == 4 and summary["frames"] == sum(LENGTHS)


@pytest.mark.slow
def test_a_corrupt_recording_is_reported_and_the_rest_complete(env):
    root, rgbd, held = env
    out, entries = _job(os.path.join(root, "corrupt"), corrupt=(1,))
    lines = []
    stats = run_batch(rgbd, held, entries, out, OPTIONS, log=lines.append)
    merged = stats["merged"]
    assert merged["finished"] == 3
    assert [f["name"] for f in merged["failed"]] == ["rec_01"]
    assert "not a readable .npz" in merged["failed"][0]["error"]
    assert any("rec_01: FAILED (open)" in line for line in lines)
    assert os.path.isfile(os.path.join(out, "failed", "rec_01.json"))
    assert not os.path.exists(os.path.join(out, "recordings", "rec_01"))
    names = {r["recording"] for r in _rows(os.path.join(out, "merged", "values.csv"))}
    assert names == {"rec_00", "rec_02", "rec_03"}
    # repaired, the rerun scores it alone and clears the failure
    fx.recording(entries[1].path, LENGTHS[1], seed=101)
    stats = run_batch(rgbd, held, entries, out, OPTIONS, log=_quiet)
    assert stats["scored"] == ["rec_01"] and len(stats["skipped"]) == 3
    assert stats["merged"]["finished"] == 4 and not stats["merged"]["failed"]
    assert not os.path.exists(os.path.join(out, "failed", "rec_01.json"))


@pytest.mark.slow
def test_a_failure_record_that_cannot_be_written_fails_that_recording_alone(env, monkeypatch):
    """A recording whose own failure cannot be recorded (the file system refuses the name,
    the disk is full) is failed in the summary; the others are scored and merged."""
    import errno

    from jaxrisk.jobs import folder

    def refuse(*args, **kwargs):
        raise OSError(errno.ENAMETOOLONG, "File name too long")

    monkeypatch.setattr(folder, "write_failure", refuse)
    root, rgbd, held = env
    out, entries = _job(os.path.join(root, "unwritable"), corrupt=(2,))
    lines = []
    stats = run_batch(rgbd, held, entries, out, OPTIONS, log=lines.append)
    merged = stats["merged"]
    assert merged["finished"] == 3 and [f["name"] for f in merged["failed"]] == ["rec_02"]
    assert any("rec_02: its failure record could not be written" in line for line in lines)
    names = {r["recording"] for r in _rows(os.path.join(out, "merged", "values.csv"))}
    assert names == {"rec_00", "rec_01", "rec_03"}
    assert os.path.isfile(os.path.join(out, "report.html"))


@pytest.mark.slow
def test_a_chunk_over_the_memory_budget_fails_each_recording_with_the_reason(env):
    root, rgbd, held = env
    out, entries = _job(os.path.join(root, "budget"))
    big = dataclasses.replace(OPTIONS, chunk=10**8)
    stats = run_batch(rgbd, held, entries, out, big, log=_quiet)
    merged = stats["merged"]
    assert merged["finished"] == 0 and len(merged["failed"]) == len(entries)
    assert all(f["stage"] == "open" and "memory budget" in f["error"] for f in merged["failed"])


@pytest.mark.slow
def test_rerun_skips_what_is_done_and_redoes_what_changed(env):
    root, rgbd, held = env
    out, entries = _job(os.path.join(root, "resume"))
    run_batch(rgbd, held, entries, out, OPTIONS, log=_quiet)
    record = os.path.join(out, "recordings", "rec_00", "record.json")
    before = os.stat(record).st_mtime_ns
    lines = []
    stats = run_batch(rgbd, held, entries, out, OPTIONS, log=lines.append)
    assert stats["scored"] == [] and len(stats["skipped"]) == 4
    assert os.stat(record).st_mtime_ns == before  # untouched
    # damaged output, changed input (same size, new bytes), a partial folder of a killed run
    with open(os.path.join(out, "recordings", "rec_00", "values.csv"), "a") as f:
        f.write("rec_00,99,,solo cup,0.0,1\n")
    fx.recording(entries[2].path, LENGTHS[2], seed=999)
    os.utime(entries[3].path)  # touched only: same bytes, nothing to redo
    partial = os.path.join(out, "recordings", "rec_01.partial-deadbeef")
    os.makedirs(partial)
    lines = []
    stats = run_batch(rgbd, held, entries, out, OPTIONS, log=lines.append)
    assert sorted(stats["scored"]) == ["rec_00", "rec_02"]
    assert sorted(stats["skipped"]) == ["rec_01", "rec_03"]
    assert "rec_00: redo (values.csv has changed)" in lines
    assert "rec_02: redo (its input changed)" in lines
    rows = _rows(os.path.join(out, "recordings", "rec_00", "values.csv"))
    assert len(rows) == LENGTHS[0] * 2  # the damage is gone
    # rec_01 was never redone, so its stray partial folder stays until it is
    shutil.rmtree(partial)


@pytest.mark.slow
def test_other_settings_are_refused_unless_restarted(env):
    root, rgbd, held = env
    out, entries = _job(os.path.join(root, "settings"))
    run_batch(rgbd, held, entries[:2], out, OPTIONS, log=_quiet)
    other = held_objects(rgbd.scorer.bundle, names=["knife"])
    with pytest.raises(ValueError, match=r"other settings \(held \['solo cup', 'knife'\] → "):
        run_batch(rgbd, other, entries, out, OPTIONS, log=_quiet)
    with pytest.raises(ValueError, match="outputs"):
        run_batch(rgbd, held, entries, out, BatchOptions(chunk=4, every=2), log=_quiet)
    stats = run_batch(rgbd, other, entries[:1], out, OPTIONS, restart=True, log=_quiet)
    assert stats["scored"] == ["rec_00"] and stats["merged"]["held"] == ["knife"]
    assert sorted(os.listdir(os.path.join(out, "recordings"))) == ["rec_00"]
    # chunk and loader threads do not change the values: the same job
    stats = run_batch(rgbd, other, entries[:1], out, BatchOptions(chunk=2), log=_quiet)
    assert stats["skipped"] == ["rec_00"]
    # bfloat16 matmuls are other values: refused before anything is scored
    fast = RGBDScorer(
        rgbd.backbone.module(),
        rgbd.scorer.bundle,
        dataclasses.replace(rgbd.scorer.config, matmul_dtype="bfloat16"),
        dataclasses.replace(rgbd.dense, matmul_dtype=None),
    )
    assert fast.dense.matmul_dtype == "bfloat16"
    with pytest.raises(ValueError, match="other settings"):
        run_batch(fast, other, entries[:1], out, OPTIONS, log=_quiet)


@pytest.mark.slow
def test_pictures_and_a_foreign_out_folder(env):
    root, rgbd, held = env
    out, entries = _job(os.path.join(root, "pictures"))
    pictures = BatchOptions(chunk=4, pictures=True, every=2, plots=True)
    dino = DINOv3.from_pretrained(os.path.join(root, "dino"))
    images = RGBDScorer(dino, rgbd.scorer.bundle, ScoreConfig("depth", outputs="images"))
    stats = run_batch(images, held, entries[1:2], out, pictures, log=_quiet)
    _check_thumbnails(stats["report"], root)
    folder = os.path.join(out, "recordings", "rec_01")
    record = json.load(open(os.path.join(folder, "record.json")))
    assert "frames/rec_01/solo_cup/000000_risk.png" in record["outputs"]
    assert "frames/rec_01/solo_cup/000001_risk.png" not in record["outputs"]  # every 2nd
    assert "values_solo_cup.png" in record["outputs"]
    foreign = os.path.join(root, "foreign")
    os.makedirs(foreign)
    open(os.path.join(foreign, "notes.txt"), "w").close()
    with pytest.raises(ValueError, match="not a jaxrisk batch job"):
        run_batch(rgbd, held, entries, foreign, OPTIONS, log=_quiet)


@pytest.mark.slow
def test_one_run_per_process_and_one_manifest_for_all(env):
    from jaxrisk.jobs import folder as batch_records

    root, rgbd, held = env
    out, entries = _job(os.path.join(root, "locked"))
    busy = batch_records.lock(out, 0)  # another run of process 0 still working
    try:
        with pytest.raises(ValueError, match="another run of this job .process 0. is still"):
            run_batch(rgbd, held, entries, out, OPTIONS, log=_quiet)
    finally:
        busy.close()
    settings = batch_records.job_settings(rgbd, held, OPTIONS)
    doc = batch_records.prepare_job(out, settings, entries)
    key = batch_records.settings_key(settings)
    assert batch_records.check_job(out, key, entries)["run"] == doc["run"]
    with pytest.raises(ValueError, match="other recordings than this process's manifest"):
        batch_records.check_job(out, key, entries[:2])
    with pytest.raises(ValueError, match="every process must be given the same models"):
        batch_records.check_job(out, "0" * 16, entries)


@pytest.mark.slow
def test_a_frame_that_does_not_decode_fails_its_recording_at_decode(env):
    from jaxrisk.jobs.manifest import parse_manifest
    from jaxrisk.readers.recording import read_npz
    from jaxrisk.writers.recording import write_directory

    root, rgbd, held = env
    folder = os.path.join(root, "decode")
    os.makedirs(folder)
    npz = fx.recording(os.path.join(folder, "a.npz"), 6, seed=7)
    write_directory(os.path.join(folder, "rec_dir"), read_npz(npz))
    pngs = sorted(
        os.path.join(d, f)
        for d, _, files in os.walk(os.path.join(folder, "rec_dir"))
        for f in files
        if f.endswith(".png") and "rgb" in d
    )
    with open(pngs[4], "wb") as f:  # frame 4's colour: not an image any more
        f.write(b"not a png")
    entries = parse_manifest("rec_dir\na.npz\n", folder)
    stats = run_batch(rgbd, held, entries, os.path.join(folder, "out"), OPTIONS, log=_quiet)
    failed = stats["merged"]["failed"]
    assert [(f["name"], f["stage"]) for f in failed] == [("rec_dir", "decode")]
    assert stats["scored"] == ["a"]


def _check_thumbnails(report: str, root: str) -> None:
    """The report embeds the riskiest frames' pictures, and the browser decodes them."""
    import re

    from tests.browser import render

    dom, _ = render(report, os.path.join(root, "browser"))
    assert 'data-ready="1"' in dom
    shown = int(re.search(r'data-images="(\d+)"', dom).group(1))
    embedded = dom.count('src="data:image/png;base64,')
    assert shown == embedded >= 2  # overlay and risk of the frames pictured (every 2nd)
    assert re.search(r"rec_01, frame [02]: risk 0\.\d{3}", dom)

"""Every user error on the command line ends in one ``error:`` line and exit code 2, before
any compute; output paths are checked first."""

import json
import os
import shutil

import numpy as np
import pytest

from jaxrisk.cli import main
from jaxrisk.storage.integrity import seal
from jaxrisk.world.demonstrator import recording
from jaxrisk.world.sim import World, WorldConfig
from jaxrisk.writers.recording import write_npz

GOAL = ["--start", "0", "0", "1", "--goal", "1", "0", "1"]


@pytest.fixture(scope="module")
def files(tmp_path_factory, bundle):
    from jaxrisk import save_bundle

    d = tmp_path_factory.mktemp("faults")
    save_bundle(d / "B", bundle)
    world = World(WorldConfig(features=16, height=48, width=64, focal=55.0, frames=6, seed=4))
    write_npz(d / "rec.npz", recording(world, 0)[0])
    data = (d / "rec.npz").read_bytes()
    (d / "trunc.npz").write_bytes(data[: len(data) // 2])
    arrays = dict(np.load(d / "rec.npz"))
    np.savez(d / "focal0.npz", **{**arrays, "intrinsics": np.float32([0, 55, 32, 24])})
    np.save(d / "batch.npy", np.zeros((2, 2), np.float32))
    (d / "a_file").write_text("x")
    (d / "a_dir").mkdir()
    (d / "other").mkdir()
    (d / "other" / "keep.txt").write_text("mine")
    return d


def _one_error(capsys, argv, match: str) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.startswith("error:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert match in lines[0], lines[0]
    return lines[0]


def _bundle_copy(files, name: str, meta_bytes: bytes):
    target = files / name
    shutil.rmtree(target, ignore_errors=True)
    shutil.copytree(files / "B", target)
    (target / "meta.json").write_bytes(meta_bytes)
    return str(target)


def test_output_paths_are_checked_before_any_compute(files, capsys):
    d = str(files)
    _one_error(capsys, ["demo", "--out", f"{d}/a_file"], "exists and is not a directory")
    _one_error(capsys, ["demo", "--out", f"{d}/other"], "not a jaxrisk demo output")
    _one_error(capsys, ["demo", "--out", "/proc/jaxrisk/x"], "cannot write in '/proc/jaxrisk'")
    _one_error(capsys, ["example", "--out", f"{d}/a_file"], "exists and is not a directory")
    _one_error(capsys, ["plan", "--input", f"{d}/rec.npz", *GOAL, "--out", "/proc/jr/p"], "/proc")
    batch = ["score", "--bundle", f"{d}/B", "--input", f"{d}/rec.npz"]
    _one_error(capsys, [*batch, "--out", f"{d}/other"], "not a jaxrisk score output")
    assert (files / "other" / "keep.txt").read_text() == "mine"
    assert not [n for n in os.listdir(d) if ".partial-" in n]


def test_bad_files_name_themselves(files, capsys):
    d = str(files)
    score = ["score", "--bundle", f"{d}/B", "--out", f"{d}/s"]
    _one_error(
        capsys, [*score, "--input", f"{d}/batch.npy"], "batch.npy: not a recording (expected .npz"
    )
    _one_error(capsys, [*score, "--input", f"{d}/trunc.npz"], "trunc.npz: not a readable .npz")
    plan = ["plan", "--input", f"{d}/trunc.npz", *GOAL, "--out", f"{d}/p"]
    _one_error(capsys, plan, "trunc.npz: not a readable .npz")
    meta = json.loads((files / "B" / "meta.json").read_text())
    b = _bundle_copy(files, "latin1", b"\xff\xfe{")
    _one_error(capsys, ["bundle", "info", b], "meta.json: not UTF-8 text")
    del meta["likelihood"]
    meta["seal"] = seal(meta)  # past the seal: the key checks
    b = _bundle_copy(files, "nolik", json.dumps(meta).encode())
    _one_error(capsys, ["bundle", "info", b], "missing key 'likelihood'")


def test_training_errors_come_before_the_epochs(files, capsys):
    d = str(files)
    t = ["train", "--recordings", f"{d}/rec.npz", "--epochs", "1", "--batch-size", "8"]
    _one_error(capsys, [*t, "--out", f"{d}/t1", "--checkpoints", f"{d}/a_file"], "is a file")
    _one_error(capsys, [*t, "--out", f"{d}/t1", "--ratings", f"{d}/a_dir"], "is a directory")
    for heads in ("0", "-3", "5"):
        _one_error(capsys, [*t, "--out", f"{d}/t1", "--heads", heads], "--heads must be ≥ 1")
    _one_error(capsys, [*t, "--out", f"{d}/other", "--overwrite"], "not a jaxrisk bundle")
    bad = ["train", "--recordings", f"{d}/trunc.npz", "--out", f"{d}/t1"]
    _one_error(capsys, bad, "trunc.npz: not a readable .npz")
    bad = ["train", "--recordings", f"{d}/focal0.npz", "--out", f"{d}/t1"]
    _one_error(capsys, bad, "fx, fy > 0")
    assert not (files / "t1").exists() and (files / "other" / "keep.txt").exists()


def test_argument_values_are_refused_by_the_parser(capsys):
    for argv in (["demo", "--out", "x", "--frames", "1"], ["demo", "--out", "x", "--frames", "0"]):
        with pytest.raises(SystemExit) as exit_:
            main(argv)
        assert exit_.value.code == 2
        assert "expected an integer ≥ 2" in capsys.readouterr().err


def test_second_pass_probes_end_in_one_error_line(files, capsys):
    """--resume without --checkpoints, prior set onto an existing bundle (the CLI's words,
    not Python's), bundle info on a bundle with a flipped array byte, float depth that is
    millimetres."""
    d = str(files)
    t = ["train", "--recordings", f"{d}/rec.npz", "--epochs", "1", "--out", f"{d}/t9"]
    _one_error(capsys, [*t, "--resume"], "--resume continues from --checkpoints DIR/last")
    (files / "r.csv").write_text("object_a,object_b,rating_1_unsafe_5_safe,reason\n")
    sp = ["prior", "set", "--bundle", f"{d}/B", "--ratings", f"{d}/r.csv"]
    line = _one_error(capsys, [*sp, "--out", f"{d}/other"], "exists; pass --overwrite")
    assert "overwrite=True" not in line
    b = _bundle_copy(files, "flipped", (files / "B" / "meta.json").read_bytes())
    meta = json.loads((files / "B" / "meta.json").read_text())
    name = next(n for n in sorted(meta["checksums"]) if "/d/" in n)
    data = bytearray((files / "flipped" / name).read_bytes())
    data[0] ^= 0x10
    (files / "flipped" / name).write_bytes(bytes(data))
    _one_error(capsys, ["bundle", "info", b], f"corrupt: {name} changed since it was saved")
    arrays = dict(np.load(files / "rec.npz"))
    arrays["depth"] = arrays["depth"] * np.float32(1000.0)  # millimetres, as float
    del arrays["depth_unit"]  # the unit is then taken from the dtype: metres
    np.savez(files / "mm_as_m.npz", **arrays)
    tm = ["train", "--recordings", f"{d}/mm_as_m.npz", "--epochs", "1", "--out", f"{d}/t8"]
    _one_error(capsys, tm, "median valid depth")

"""``jaxrisk batch`` as users run it: one process with two devices, and two processes on
127.0.0.1 under jax.distributed (a local coordinator, gloo collectives on CPU), one of them
killed mid-run and the job rerun."""

import csv
import json
import os
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from tests import batch_fixtures as fx

LENGTHS = [6, 150, 4, 150, 5, 150, 3]  # process 1 of 2 gets the long ones
CORRUPT = (4,)


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def job(tmp_path_factory):
    root = str(tmp_path_factory.mktemp("batch_processes"))
    fx.tiny_checkpoint(os.path.join(root, "dino"))
    fx.bundle(os.path.join(root, "B"))
    manifest = fx.dataset(root, LENGTHS, corrupt=CORRUPT)
    argv = [sys.executable, "-m", "jaxrisk", "batch", "--backbone", os.path.join(root, "dino")]
    argv += ["--bundle", os.path.join(root, "B"), "--manifest", manifest, "--chunk", "2"]
    argv += ["--distance", "depth", "--held", "solo cup", "--held", "knife"]
    return root, argv


def _env(devices: int = 1) -> dict:
    env = dict(os.environ, HF_HUB_OFFLINE="1", JAX_PLATFORMS="cpu", PYTHONUNBUFFERED="1")
    env["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={devices}"
    return env


def _values(out: str) -> list[dict]:
    with open(os.path.join(out, "merged", "values.csv")) as f:
        return list(csv.DictReader(f))


def _same(a: list[dict], b: list[dict]) -> None:
    key = ("recording", "frame", "held", "valid")
    assert [tuple(r[k] for k in key) for r in a] == [tuple(r[k] for k in key) for r in b]
    np.testing.assert_allclose(
        [float(r["risk"]) for r in a], [float(r["risk"]) for r in b], atol=1e-6
    )


@pytest.fixture(scope="module")
def reference(job):
    """One process, two devices side by side."""
    root, argv = job
    out = os.path.join(root, "one")
    run = subprocess.run(
        [*argv, "--out", out], env=_env(devices=2), capture_output=True, text=True, timeout=300
    )
    assert run.returncode == 1, run.stderr  # the corrupt recording
    return out, run


@pytest.mark.slow
def test_one_process_reports_the_corrupt_recording(job, reference):
    out, run = reference
    summary = json.load(open(os.path.join(out, "merged", "summary.json")))
    assert summary["finished"] == len(LENGTHS) - 1
    assert [f["name"] for f in summary["failed"]] == ["rec_04"]
    assert "6/7 recordings finished" in run.stdout and "1 failed" in run.stdout
    assert "failed: rec_04 (open)" in run.stderr
    rows = _values(out)
    assert len(rows) == 2 * (sum(LENGTHS) - LENGTHS[4])
    assert {r["recording"] for r in rows} == {f"rec_{i:02d}" for i in range(7)} - {"rec_04"}


def _start(argv, out, port, i):
    cmd = [*argv, "--out", out, "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2"]
    cmd += ["--process-id", str(i), "--heartbeat-timeout", "5", "--init-timeout", "60"]
    return subprocess.Popen(
        cmd, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def _done(out: str, name: str) -> bool:
    return os.path.isfile(os.path.join(out, "recordings", name, "record.json"))


@pytest.mark.slow
def test_two_processes_killed_and_rerun_equal_one(job, reference):
    root, argv = job
    out = os.path.join(root, "two")
    mine = [f"rec_{i:02d}" for i in range(1, len(LENGTHS), 2)]  # process 1's share
    port = _port()
    procs = [_start(argv, out, port, i) for i in range(2)]
    deadline = time.time() + 240
    while not _done(out, mine[0]) and time.time() < deadline:
        assert procs[1].poll() is None, procs[1].communicate()[1]
        time.sleep(0.01)
    procs[1].send_signal(signal.SIGKILL)  # mid-run: its first recording done, not the rest
    procs[1].wait()
    done_then = [n for n in mine if _done(out, n)]
    assert mine[0] in done_then and len(done_then) < len(mine)
    stamps = {n: os.stat(os.path.join(out, "recordings", n, "record.json")).st_mtime_ns
              for n in done_then}  # fmt: skip
    _, err = procs[0].communicate(timeout=120)  # ended by the coordination service
    assert procs[0].returncode != 0
    assert not os.path.exists(os.path.join(out, "merged"))  # never merged
    # the same command again finishes the job without redoing what was done
    port = _port()
    procs = [_start(argv, out, port, i) for i in range(2)]
    results = [p.communicate(timeout=300) for p in procs]
    # process 0 had rec_04, which failed (and it merges); process 1 finished its share
    assert [p.returncode for p in procs] == [1, 0], results[0][1][-3000:]
    out0, err0 = results[0]
    out1, err1 = results[1]
    assert f"{len(done_then)} done earlier (checked)" in err1
    assert "3 recordings finished" not in out0 and "6/7 recordings finished" in out0
    assert "process 1/2: scored" in out1 and "merged" not in out1  # written once, by 0
    for name, stamp in stamps.items():  # not redone
        path = os.path.join(out, "recordings", name, "record.json")
        assert os.stat(path).st_mtime_ns == stamp
    records = {n: json.load(open(os.path.join(out, "recordings", n, "record.json")))
               for n in mine}  # fmt: skip
    assert {r["process"] for r in records.values()} == {1}
    summary = json.load(open(os.path.join(out, "merged", "summary.json")))
    assert [f["name"] for f in summary["failed"]] == ["rec_04"]
    assert [p["process"] for p in summary["processes"]] == [0, 1]
    _same(_values(out), _values(reference[0]))
    with (
        open(os.path.join(out, "merged", "trajectories.csv")) as f,
        open(os.path.join(reference[0], "merged", "trajectories.csv")) as g,
    ):
        a, b = list(csv.DictReader(f)), list(csv.DictReader(g))
    np.testing.assert_allclose(
        [float(r["risk"]) for r in a], [float(r["risk"]) for r in b], atol=1e-6
    )
    ranking = json.load(open(os.path.join(out, "merged", "ranking.json")))
    expected = json.load(open(os.path.join(reference[0], "merged", "ranking.json")))
    for held in ("solo cup", "knife"):
        assert [e["recording"] for e in ranking[held]] == [e["recording"] for e in expected[held]]


@pytest.mark.slow
def test_slurm_detection_with_distributed(job, reference):
    """``srun jaxrisk batch --distributed``: JAX finds the coordinator, count and rank in
    SLURM's variables (faked here for two tasks on this host)."""
    root, argv = job
    out = os.path.join(root, "slurm")
    job_id = str(_port())  # the coordinator port is derived from the job id
    procs = []
    for i in range(2):
        env = dict(_env(), SLURM_JOB_ID=job_id, SLURM_STEP_NODELIST="localhost")
        env.update(SLURM_NTASKS="2", SLURM_PROCID=str(i), SLURM_LOCALID=str(i))
        procs.append(subprocess.Popen([*argv, "--out", out, "--distributed"], env=env,
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                      text=True))  # fmt: skip
    results = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [1, 0], results[0][1][-3000:]
    assert "[process 1/2]" in results[1][1]
    _same(_values(out), _values(reference[0]))


@pytest.mark.slow
def test_a_process_given_other_arguments_stops_the_job_without_a_hang(job):
    root, argv = job
    out = os.path.join(root, "mismatch")
    port = _port()
    first = _start(argv, out, port, 0)
    other = [a if a != "knife" else "laptop" for a in argv]  # process 1: another held object
    second = subprocess.Popen(
        [*other, "--out", out, "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2",
         "--process-id", "1", "--heartbeat-timeout", "5", "--init-timeout", "60"],
        env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    out1, err1 = second.communicate(timeout=240)
    out0, err0 = first.communicate(timeout=240)
    assert second.returncode == 2 and "every process must be given the same" in err1
    assert err1.count("error:") == 1 and "Traceback" not in err1
    assert first.returncode == 1 and "process 1 stopped:" in err0
    summary = json.load(open(os.path.join(out, "merged", "summary.json")))
    assert {m["name"] for m in summary["missing"]} == {f"rec_{i:02d}" for i in range(1, 7, 2)}
    assert summary["processes"][1]["error"].startswith("'")

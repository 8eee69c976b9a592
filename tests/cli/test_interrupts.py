"""Ctrl-C and SIGKILL at several moments of a real command: exit code 130, one error line,
and the output directory holds the complete old set or the complete new one, never a mix."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

EXAMPLE = ["example", "--b", "2", "--t", "2", "--size", "32x32", "--images"]
SET = ["images.npz", "ranking.json", "values.csv"]


def _start(out, *extra):
    env = dict(os.environ, HF_HUB_OFFLINE="1", PYTHONUNBUFFERED="1")
    argv = [sys.executable, "-m", "jaxrisk", *EXAMPLE, "--out", str(out), *extra]
    pipe = subprocess.PIPE
    return subprocess.Popen(argv, stdout=pipe, stderr=pipe, text=True, env=env)


def _snapshot(out) -> dict:
    return {n: (out / n).read_bytes() for n in sorted(os.listdir(out))}


def _complete_new_set(out) -> bool:
    if sorted(os.listdir(out)) != SET:
        return False
    with np.load(out / "images.npz") as f:
        return "risk" in f.files


@pytest.mark.slow
def test_an_interrupted_run_leaves_a_complete_set(tmp_path):
    out = tmp_path / "out"
    begin = time.perf_counter()
    p = _start(out, "--seed", "1")
    assert p.wait(timeout=300) == 0, p.stderr.read()
    seconds = time.perf_counter() - begin
    # early, late for each signal (interleaved points: together they cover the run)
    for how, share in [(signal.SIGINT, s) for s in (0.2, 0.75)] + [
        (signal.SIGKILL, s) for s in (0.45, 0.9)
    ]:
        before = _snapshot(out)
        p = _start(out)
        time.sleep(share * seconds)
        p.send_signal(how)
        _, err = p.communicate(timeout=120)
        assert "Traceback" not in err and "Exception ignored" not in err, err
        if how == signal.SIGINT:
            assert p.returncode in (130, 0), err  # 0: the run had already finished
            if p.returncode == 130:
                assert err.strip().splitlines()[-1] == "error: interrupted"
            # a clean exit leaves no temporary beside the set
            assert os.listdir(tmp_path) == ["out"], os.listdir(tmp_path)
        else:
            assert p.returncode in (-signal.SIGKILL, 0)
        now = _snapshot(out)
        assert now == before or _complete_new_set(out), (how, share, sorted(now))
    p = _start(out, "--seed", "1")  # the next run cleans whatever a kill left
    assert p.wait(timeout=300) == 0
    assert os.listdir(tmp_path) == ["out"] and _complete_new_set(out)


@pytest.mark.slow
def test_ctrl_c_early_in_the_demo_is_never_swallowed(tmp_path):
    env = dict(os.environ, HF_HUB_OFFLINE="1")
    argv = [sys.executable, "-m", "jaxrisk", "demo", "--out", str(tmp_path / "d"), "--frames", "2"]
    p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    time.sleep(1.0)
    p.send_signal(signal.SIGINT)
    start = time.perf_counter()
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert time.perf_counter() - start < 8.0  # held at most PATIENCE_S, then ended
    assert "Exception ignored" not in err and "Traceback" not in err
    assert os.listdir(tmp_path) == []


@pytest.mark.slow
def test_the_handler_raises_only_outside_jax():
    import jax

    from jaxrisk.cli.interrupts import safe_to_raise

    assert safe_to_raise(sys._getframe())
    seen = []

    def spy(x):
        seen.append(safe_to_raise(sys._getframe()))  # called while jax traces
        return x

    jax.jit(spy)(1.0)
    assert seen == [False]


def test_the_import_machinery_is_never_where_it_is_raised():
    """A module lock's weak-reference callback in the import system prints the exception and
    loses it: the frame the signal lands in must not be the import system's own."""
    from jaxrisk.cli.interrupts import safe_to_raise

    seen = {}

    class Finder:
        def find_spec(self, name, path=None, target=None):
            if name == "no_such_module_for_the_interrupt_test":
                here = sys._getframe()
                seen["own"] = safe_to_raise(here)  # our code, run by an import
                seen["machinery"] = safe_to_raise(here.f_back)  # importlib's frame
                seen["file"] = here.f_back.f_code.co_filename
            return None

    finder = Finder()
    sys.meta_path.insert(0, finder)
    try:
        with pytest.raises(ModuleNotFoundError):
            __import__("no_such_module_for_the_interrupt_test")
    finally:
        sys.meta_path.remove(finder)
    assert seen["file"].startswith("<frozen importlib"), seen
    assert seen == {"own": True, "machinery": False, "file": seen["file"]}

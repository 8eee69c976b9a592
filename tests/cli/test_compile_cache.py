"""The command's persistent compilation cache: where it lives, when it is off, a damaged
entry healed (a real ``python -m jaxrisk`` run against a cache whose entries are torn)."""

import os
import subprocess
import sys

import pytest

from jaxrisk.cli import compile_cache
from jaxrisk.cli.compile_cache import cache_dir, enable, forget, machine_key


def _cpuinfo(tmp_path, name, flags):
    path = tmp_path / name
    path.write_text(f"processor\t: 0\nmodel name\t: Test CPU\nflags\t\t: {flags}\n" * 2)
    return str(path)


@pytest.mark.slow
def test_the_folder_is_per_machine_and_follows_the_settings(tmp_path):
    avx2 = _cpuinfo(tmp_path, "a", "fpu sse2 avx2")
    assert machine_key(avx2) == machine_key(_cpuinfo(tmp_path, "b", "fpu sse2 avx2"))
    assert machine_key(avx2) != machine_key(_cpuinfo(tmp_path, "c", "fpu sse2 avx2 avx512f"))
    assert machine_key(str(tmp_path / "none")).startswith("cpu-")  # no /proc/cpuinfo
    env = {"XDG_CACHE_HOME": str(tmp_path / "xdg")}
    assert cache_dir(env, avx2) == str(tmp_path / "xdg" / "jaxrisk" / "xla" / machine_key(avx2))
    mine = dict(env, JAXRISK_COMPILATION_CACHE=str(tmp_path / "mine"))
    assert cache_dir(mine, avx2) == str(tmp_path / "mine" / machine_key(avx2))
    for off in ("off", "0", "False", "no", ""):
        assert cache_dir(dict(env, JAXRISK_COMPILATION_CACHE=off), avx2) is None
    assert cache_dir(dict(env, JAX_COMPILATION_CACHE_DIR="/theirs"), avx2) is None


@pytest.mark.slow
def test_enable_keeps_the_users_settings_and_gives_up_on_an_unwritable_folder(tmp_path, capsys):
    env = {"JAXRISK_COMPILATION_CACHE": str(tmp_path / "c"), "JAX_COMPILATION_CACHE_MAX_SIZE": "5"}
    path = enable(env)
    assert os.path.isdir(path) and env["JAX_COMPILATION_CACHE_DIR"] == path
    assert env["JAX_COMPILATION_CACHE_MAX_SIZE"] == "5"  # the user's own value stays
    assert float(env["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"]) == compile_cache.MIN_COMPILE_S
    (tmp_path / "file").write_text("")
    blocked = {"JAXRISK_COMPILATION_CACHE": str(tmp_path / "file")}
    assert enable(blocked) is None and "JAX_COMPILATION_CACHE_DIR" not in blocked
    err = capsys.readouterr().err
    assert err.startswith("warning: JAXRISK_COMPILATION_CACHE=") and err.count("\n") == 1


@pytest.mark.slow
def test_forget_removes_only_that_programs_entries_in_our_own_folder(tmp_path, monkeypatch):
    names = ["jit_step-abc-cache", "jit_step-abc-atime", "jit_stepper-d-cache", "jit_x-e-cache"]
    for name in names:
        (tmp_path / name).write_bytes(b"x")
    message = "Error reading persistent compilation cache entry for 'jit_step': error: torn"
    monkeypatch.setattr(compile_cache, "_active", [])
    assert forget(message) is None and len(os.listdir(tmp_path)) == 4  # not our folder
    monkeypatch.setattr(compile_cache, "_active", [str(tmp_path)])
    assert forget("some other warning") is None
    assert forget(message) == "jit_step"
    assert sorted(os.listdir(tmp_path)) == ["jit_stepper-d-cache", "jit_x-e-cache"]


@pytest.mark.slow
def test_a_torn_cache_entry_costs_one_compilation_and_is_replaced(tmp_path):
    cache = tmp_path / "cache"
    env = dict(os.environ, HF_HUB_OFFLINE="1", JAXRISK_COMPILATION_CACHE=str(cache))
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    env["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"

    def example(out):
        argv = [sys.executable, "-m", "jaxrisk", "example", "--out", str(tmp_path / out)]
        argv += ["--b", "2", "--t", "2", "--size", "32x48"]
        return subprocess.run(argv, env=env, capture_output=True, text=True, timeout=300)

    first = example("a")
    assert first.returncode == 0, first.stderr
    (folder,) = cache.iterdir()
    entries = sorted(folder.glob("*-cache"))
    assert entries, "nothing was cached"
    sizes = {p.name: p.stat().st_size for p in entries}
    for p in entries:  # a process killed while writing leaves a truncated file
        p.write_bytes(p.read_bytes()[: len(p.read_bytes()) // 3])
    second = example("b")
    assert second.returncode == 0, second.stderr
    assert "warning: a damaged compilation cache entry" in second.stderr
    assert "Traceback" not in second.stderr and "UserWarning" not in second.stderr
    read = lambda out: (tmp_path / out / "values.csv").read_text()  # noqa: E731
    assert read("a") == read("b")
    for p in folder.glob("*-cache"):  # stored again in full
        assert p.stat().st_size > sizes.get(p.name, 0) // 2, p.name
    env["JAXRISK_COMPILATION_CACHE"] = "off"
    env["XDG_CACHE_HOME"] = str(tmp_path / "xdg")
    assert example("c").returncode == 0 and not (tmp_path / "xdg").exists()

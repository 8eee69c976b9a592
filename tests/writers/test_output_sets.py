"""Every writer of an output set follows one rule (``jaxrisk.writers.atomic``): it replaces only
a missing path, an empty directory or an earlier output of its own kind; a file or a
folder of something else is refused and left byte for byte as it was; a symbolic link is
followed — the link stays, its target receives the set — and nothing else in the parent
(no ``.old-*``, no ``.partial-*``) is left behind."""

import os

import hypothesis.strategies as st
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from jaxrisk.writers import atomic


def _snapshot(root) -> dict:
    """Every entry under ``root``: links as their targets, files as their bytes."""
    out = {}
    for folder, dirs, files in os.walk(root):
        for name in dirs + files:
            full = os.path.join(folder, name)
            rel = os.path.relpath(full, root)
            if os.path.islink(full):
                out[rel] = ("link", os.readlink(full))
            elif os.path.isdir(full):
                out[rel] = ("dir",)
            else:
                out[rel] = ("file", open(full, "rb").read())
    return out


def _lay(root, state: str, name: str, marker: str) -> str:
    """Make ``root/name`` in ``state``; returns its path."""
    path = os.path.join(root, name)
    if state == "empty":
        os.makedirs(path)
    elif state == "foreign":
        os.makedirs(os.path.join(path, "sub"))
        open(os.path.join(path, "notes.txt"), "w").write("mine")
        open(os.path.join(path, "sub", marker + ".bak"), "w").write("mine too")
    elif state == "own":
        os.makedirs(path)
        open(os.path.join(path, marker), "w").write("an earlier output")
        open(os.path.join(path, "stale.txt"), "w").write("from the earlier output")
    elif state == "file":
        open(path, "w").write("a user file")
    elif state.startswith("link-"):
        target = _lay(root, state[5:], name + "-target", marker)
        os.symlink(os.path.basename(target), path)
    elif state == "dangling":
        os.symlink(name + "-nowhere", path)
    elif state == "loop":
        os.symlink(name, path)
    return path


STATES = ["missing", "empty", "foreign", "own", "file"]
STATES += ["link-empty", "link-foreign", "link-own", "link-file"]
REFUSED = {"foreign", "file", "link-foreign", "link-file", "loop"}


def _check(root, path, state, before, write, marker):
    if state in REFUSED:
        with pytest.raises(ValueError, match="not a directory|not a jaxrisk"):
            write(path)
        assert _snapshot(root) == before  # nothing touched, renamed or deleted
        return
    write(path)
    target = atomic.output_target(path)
    assert os.path.isfile(os.path.join(target, marker))
    assert not os.path.exists(os.path.join(target, "stale.txt"))  # replaced whole
    after = _snapshot(root)
    if os.path.islink(path):
        assert after[os.path.basename(path)] == before[os.path.basename(path)]  # link kept
    left = {os.path.relpath(p, root).split(os.sep)[0] for p in [path, target]}
    assert {k.split(os.sep)[0] for k in after} == left  # no .old-*/.partial-* siblings


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(state=st.sampled_from([*STATES, "dangling", "loop"]), fail=st.booleans())
def test_the_output_set_rule(tmp_path_factory, state, fail):
    root = str(tmp_path_factory.mktemp("sets"))
    path = _lay(root, state, "out", "m.json")
    before = _snapshot(root)

    def write(p):
        with atomic.atomic_directory(p, marker="m.json", what="test") as tmp:
            open(os.path.join(tmp, "m.json"), "w").write("{}")
            if fail:
                raise RuntimeError("the writer failed half-way")

    if fail and state not in REFUSED:
        with pytest.raises(RuntimeError, match="half-way"):
            write(path)
        assert _snapshot(root) == before  # a failed run changes nothing
        return
    _check(root, path, state, before, write, "m.json")


def test_a_set_without_its_marker_is_never_swapped_in(tmp_path):
    (tmp_path / "out").mkdir()
    with pytest.raises(RuntimeError, match="without its m.json"):
        with atomic.atomic_directory(tmp_path / "out", marker="m.json", what="test") as tmp:
            open(os.path.join(tmp, "other.txt"), "w").write("x")
    assert sorted(os.listdir(tmp_path)) == ["out"] and not os.listdir(tmp_path / "out")


def test_recover_only_touches_its_own_siblings(tmp_path):
    for name in ("out.old-notes", "out.old-12345678x", "out.partial-final"):
        (tmp_path / name).mkdir()
    (tmp_path / "out.old-0123abcd").mkdir()
    atomic.recover(tmp_path / "out")  # out missing: the killed swap's copy is put back
    assert sorted(os.listdir(tmp_path)) == [
        "out",
        "out.old-12345678x",
        "out.old-notes",
        "out.partial-final",
    ]


def test_a_file_written_through_a_link_replaces_the_target(tmp_path):
    (tmp_path / "real.csv").write_text("old")
    os.symlink("real.csv", tmp_path / "link.csv")
    atomic.write_atomic(tmp_path / "link.csv", "new")
    assert os.path.islink(tmp_path / "link.csv") and (tmp_path / "real.csv").read_text() == "new"
    with pytest.raises(IsADirectoryError, match="is a directory"):
        atomic.write_atomic(tmp_path, "x")


# --- every writer of a set, on a foreign folder, a file and a link ---------------------


@pytest.fixture(scope="module")
def small_map(bundle):
    from jaxrisk import PointSet, ScoreConfig, build_risk_map, held_objects

    rng = np.random.default_rng(0)
    cents = np.asarray(bundle.object_lut.centroids)
    feats = cents[rng.integers(0, len(cents), size=(2, 3))] + 0.3 * rng.normal(size=(2, 3, 32))
    depth = rng.uniform(0.3, 1.4, size=(6, 8)).astype(np.float32)
    return build_risk_map(
        bundle, feats.astype(np.float32), depth, held_objects(bundle, ["solo cup"]),
        intrinsics=np.array([8.0, 8.0, 4.0, 3.0], np.float32),
        points=PointSet("pixels"), config=ScoreConfig(),
    )  # fmt: skip


def _writers(bundle, small_map):
    from jaxrisk import save_bundle
    from jaxrisk.backbone.config import DINOv3Config
    from jaxrisk.backbone.loading import random_checkpoint
    from jaxrisk.cli import main
    from jaxrisk.readers.recording import Recording
    from jaxrisk.writers.maps import export_map
    from jaxrisk.writers.recording import write_directory

    rec = Recording(
        depth=np.full((2, 4, 5), 0.8, np.float32),
        masks=np.zeros((2, 4, 5), np.int32),
        intrinsics=np.array([4.0, 4.0, 2.0, 1.5], np.float32),
        object_ids=np.array([1], np.int32),
        categories=("solo cup",),
        held=np.array([-1, -1], np.int32),
    )

    def cli(argv):
        def run(p):
            if main([*argv, "--out", str(p)]) == 2:
                raise ValueError("the command refused --out (see its error: line)")

        return run

    return {
        "bundle": ("meta.json", lambda p: save_bundle(p, bundle, overwrite=True)),
        "map": ("map.json", lambda p: export_map(p, small_map)),
        "recording": ("meta.json", lambda p: write_directory(p, rec)),
        "backbone": ("config.json", lambda p: random_checkpoint(p, DINOv3Config.tiny())),
        "example": ("values.csv", cli(["example", "--b", "2", "--t", "1", "--size", "16x24"])),
    }


@pytest.mark.parametrize("writer", ["bundle", "map", "recording", "backbone", "example"])
@pytest.mark.parametrize("state", ["foreign", "file", "link-file", "link-empty", "link-own", "own"])
def test_every_writer_follows_the_rule(tmp_path, bundle, small_map, writer, state, capsys):
    marker, write = _writers(bundle, small_map)[writer]
    path = _lay(str(tmp_path), state, "out", marker)
    before = _snapshot(tmp_path)
    if writer == "example" and state in REFUSED:
        from jaxrisk.cli import main

        assert main(["example", "--out", path]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("error:"), err
        assert _snapshot(tmp_path) == before
        return
    _check(str(tmp_path), path, state, before, write, marker)


def test_a_second_writer_of_a_set_is_refused_and_the_first_finishes(tmp_path):
    """Two processes writing one set: the second ends with an error naming the first (its
    temporary work is its own and is not swept away), the first's set lands whole."""
    import subprocess
    import sys
    import time

    out = tmp_path / "plan"
    ready = tmp_path / "ready"
    script = (
        "import os, sys, time\n"
        "from jaxrisk.writers import atomic\n"
        f"with atomic.atomic_directory({str(out)!r}, marker='plan.json', what='plan') as tmp:\n"
        "    open(os.path.join(tmp, 'plan.json'), 'w').write('{\"first\": 1}')\n"
        f"    open({str(ready)!r}, 'w').close()\n"
        "    time.sleep(3)\n"
    )
    first = subprocess.Popen([sys.executable, "-c", script])
    try:
        for _ in range(300):
            if ready.exists():
                break
            time.sleep(0.05)
        with pytest.raises(
            atomic.OutputBusyError, match=rf"being written by another process \(pid {first.pid}\)"
        ):
            with atomic.atomic_directory(out, marker="plan.json", what="plan", option="--out"):
                pass
        partial = [p for p in os.listdir(tmp_path) if ".partial-" in p]
        assert len(partial) == 1  # the first writer's, untouched
    finally:
        assert first.wait(timeout=60) == 0
    assert (out / "plan.json").read_text() == '{"first": 1}'
    assert sorted(os.listdir(tmp_path)) == ["plan", "ready"]  # no lock, no partial left
    with atomic.atomic_directory(out, marker="plan.json", what="plan") as tmp:  # free again
        (open(os.path.join(tmp, "plan.json"), "w")).write("{}")
    assert (out / "plan.json").read_text() == "{}"


def test_one_process_cannot_write_one_set_twice_at_once(tmp_path):
    with atomic.atomic_directory(tmp_path / "s", marker="m", what="score") as tmp:
        open(os.path.join(tmp, "m"), "w").close()
        with pytest.raises(atomic.OutputBusyError, match="being written"):
            with atomic.atomic_directory(tmp_path / "s", marker="m", what="score"):
                pass
    assert os.listdir(tmp_path / "s") == ["m"]


def test_a_set_whose_parent_folders_do_not_exist_yet(tmp_path):
    with atomic.atomic_directory(tmp_path / "a" / "b" / "s", marker="m", what="score") as tmp:
        open(os.path.join(tmp, "m"), "w").close()
    assert os.listdir(tmp_path / "a" / "b") == ["s"]  # the set, and no lock left beside it

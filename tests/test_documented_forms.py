"""Every documented way of naming recordings works: each ``jaxrisk`` command line of the
docs and of the commands' ``--help`` examples that reads recordings, observations or
feature batches (score, train, adapt, evaluate, plan, batch; without a backbone) is run in
a folder holding files of the names it uses — a folder of recordings for ``recs/``, its
matches for a pattern (quoted: expanded by jaxrisk; unquoted: by the shell, as here) —
and must get through reading its inputs to its work, which is stubbed out.
"""

import glob
import os
import shlex

import numpy as np
import pytest

from tests.helpers import PAGES, command_lines

COMMANDS = ("score", "train", "adapt", "evaluate", "plan", "batch")


class Reached(BaseException):  # past the commands' own error handling
    """The command read its inputs and got to its work."""


def _help_examples() -> list[str]:
    from jaxrisk.cli import parser

    lines = []
    for action in parser()._actions:
        for name, sub in (getattr(action, "choices", None) or {}).items():
            if name in COMMANDS and sub.epilog:
                text = sub.epilog.replace("\\\n", " ")  # continued lines
                for x in text.splitlines():
                    x = x.split("  #")[0].strip()
                    if x.startswith("jaxrisk ") and not set("[]|…") & set(x):
                        lines.append(x)
    return lines


def _forms() -> list[tuple[str, str]]:
    found = [(page, line) for page in PAGES for line in command_lines(page)]
    found += [("--help", line) for line in _help_examples()]
    return [
        (where, line)
        for where, line in found
        if shlex.split(line)[1] in COMMANDS and "--backbone" not in line
        and "--distributed" not in line and "--world-model" not in line
    ]  # fmt: skip


def _shape(line: str) -> tuple:
    """What a form says about its inputs: the command and, per input option, the kind of
    each value (a folder, a quoted or an unquoted pattern, a file by its extension)."""
    words = shlex.split(line)
    quoted = {w for w in words if f"'{w}'" in line or f'"{w}"' in line}
    shape, option = [words[1]], None
    for word in words[2:]:
        if word.startswith("--"):
            option = (
                word if word in ("--input", "--recordings", "--manifest", "--ratings") else None
            )
        elif option:
            kind = (
                ("quoted pattern" if word in quoted else "pattern")
                if set("*?[") & set(word)
                else "folder"
                if word.endswith("/")
                else os.path.splitext(word)[1] or "folder"
            )
            shape.append((option, kind))
    return tuple(shape)


def _distinct(forms: list[tuple[str, str]]) -> list[tuple[str, str]]:
    """One form of each shape (the first documented): the same inputs named the same way
    run the same code."""
    seen, out = set(), []
    for where, line in forms:
        if (shape := _shape(line)) not in seen:
            seen.add(shape)
            out.append((where, line))
    return out


FORMS = _distinct(_forms())


@pytest.fixture(scope="module")
def material(tmp_path_factory):
    """What the files are made of: two project recordings with feature grids, an
    observation, the embedded bundle (its 64-d features are the world's)."""
    from jaxrisk.world import demo
    from jaxrisk.world.demo_plan import scene_observation
    from jaxrisk.world.demonstrator import recording
    from jaxrisk.world.sim import World, WorldConfig

    world = World(WorldConfig())
    recs = [recording(world, 9000 + i)[0] for i in range(2)]
    obs = scene_observation(world, demo.table_scene(world), np.random.default_rng(0))
    return dict(recordings=recs, observation=obs)


def _make(path: str, option: str, material) -> None:
    """A file or folder at ``path`` of what ``option`` reads."""
    from jaxrisk import default_bundle, save_bundle
    from jaxrisk.writers.recording import write_directory, write_npz

    if os.path.exists(path.rstrip("/")):
        return
    parent = os.path.dirname(path.rstrip("/"))
    if parent:
        os.makedirs(parent, exist_ok=True)
    rec = material["recordings"][len(glob.glob("**/*.npz", recursive=True)) % 2]
    if option == "bundle":
        save_bundle(path, default_bundle())
    elif option == "manifest":
        os.makedirs("feature_recs", exist_ok=True)
        for i, r in enumerate(material["recordings"]):
            write_npz(f"feature_recs/r{i}.npz", r)
        with open(path, "w") as f:
            f.write("feature_recs/r0.npz\nfeature_recs/r1.npz\n")
    elif option == "ratings":
        with open(path, "w") as f:
            f.write("object_a,object_b,rating_1_unsafe_5_safe,reason\nknife,laptop,1,cut\n")
    elif option == "input" and os.path.basename(path) == "obs.npz":
        np.savez(path, **material["observation"])
    elif option == "input" and os.path.basename(path) == "batch.npz":
        rng = np.random.default_rng(0)
        np.savez(path, features=rng.normal(size=(2, 3, 12, 16, 64)).astype(np.float32),
                 depth=np.full((2, 3, 96, 128), 0.9, np.float32))  # fmt: skip
    elif path.endswith("/") and not path.rstrip("/").endswith(("rec2", "take")):
        for i, r in enumerate(material["recordings"]):  # a folder of recordings
            write_npz(os.path.join(path, f"rec{i}.npz"), r)
    elif path.endswith("/") or not path.endswith(".npz"):
        write_directory(path.rstrip("/"), rec)  # a recording kept as a folder
    else:
        write_npz(path, rec)


def _pattern_matches(pattern: str) -> list[str]:
    """Files for a pattern to match (its wildcards as ``a``, ``b``)."""
    return [pattern.replace("*", x).replace("?", x[0]) for x in ("a", "b")]


def _argv(line: str, material) -> list[str]:
    """The line's arguments after its files were made, unquoted patterns expanded as a
    shell would; the outputs are left alone."""
    from jaxrisk.cli import parser

    args = parser().parse_args(shlex.split(line)[1:])
    quoted = {w for w in shlex.split(line) if f"'{w}'" in line or f'"{w}"' in line}
    for option in ("input", "recordings", "manifest", "bundle", "ratings"):
        values = getattr(args, option, None)
        for value in [values] if isinstance(values, str) else values or []:
            if set("*?[") & set(value):
                for match in _pattern_matches(value):
                    _make(match, option, material)
            else:
                _make(value, option, material)
    argv = []
    for word in shlex.split(line)[1:]:
        expand = word not in quoted and set("*?") & set(word) and glob.glob(word)
        argv += sorted(glob.glob(word)) if expand else [word]
    return argv


def _stub(monkeypatch) -> None:
    """Every command's work raises :class:`Reached` (after its inputs were read)."""
    import jaxrisk.cli.score
    import jaxrisk.core.inputs
    import jaxrisk.evaluate.run
    import jaxrisk.jobs.job
    import jaxrisk.jobs.stream
    import jaxrisk.train.adapt_bundle
    import jaxrisk.train.pipeline

    def reached(*args, **kwargs):
        raise Reached

    def train_reads_then_reached(paths, *args, **kwargs):
        from jaxrisk.readers.recording import read_recording

        for path in paths:  # what training does first with them
            read_recording(path)
        raise Reached

    for module, name in (
        (jaxrisk.cli.score, "bundle_from_args"),  # a feature batch: read and checked
        (jaxrisk.jobs.stream, "score_recordings"),
        (jaxrisk.core.inputs, "held_objects"),  # plan: the observation read
        (jaxrisk.evaluate.run, "evaluate_bundle"),
        (jaxrisk.jobs.job, "run_batch"),
        (jaxrisk.train.adapt_bundle, "adapt_bundle"),
    ):
        monkeypatch.setattr(module, name, reached)
    monkeypatch.setattr(jaxrisk.train.pipeline, "train_on_recordings", train_reads_then_reached)


@pytest.mark.slow
def test_the_forms_are_found():
    lines = [line for _, line in FORMS]
    assert any("train --recordings recs/ " in x for x in lines)
    assert any("'recs/*.npz'" in x for x in lines)  # score --help's quoted pattern
    assert len(FORMS) >= 6 and len({_shape(x) for x in lines}) == len(FORMS)


@pytest.mark.slow
@pytest.mark.parametrize("where, line", FORMS, ids=[f"{w}: {x}" for w, x in FORMS])
def test_a_documented_form_reads_its_inputs(where, line, material, tmp_path, monkeypatch, capsys):
    from jaxrisk.cli import main

    monkeypatch.chdir(tmp_path)
    argv = _argv(line, material)
    _stub(monkeypatch)
    with pytest.raises(Reached):
        code = main(argv)
        pytest.fail(f"{where}: `{line}` ended with {code}: {capsys.readouterr().err}")

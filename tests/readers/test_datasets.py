"""Inputs the way users keep them: dataset roots of the authors' layout, glob patterns and
several paths, each recording named by its folder below the root."""

import os

import pytest

from jaxrisk.readers.datasets import DatasetWarning, expand_inputs, find_recordings
from tests import sources_fixtures as fx


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    """``root/<scene>/<take>/rgb_png …`` as the authors' tools expect, plus distractors."""
    base = str(tmp_path_factory.mktemp("dataset"))
    frames = fx.frames()
    for scene, take in (("kitchen", "take_1"), ("kitchen", "take_2"), ("office", "take_1")):
        os.makedirs(os.path.join(base, scene), exist_ok=True)
        made = fx.authors_folder(os.path.join(base, scene), frames)
        os.rename(made, os.path.join(base, scene, take))
    os.makedirs(os.path.join(base, ".cache", "take_x"))  # hidden: skipped
    os.rename(
        fx.authors_folder(os.path.join(base, ".cache"), frames),
        os.path.join(base, ".cache", "take_x", "s"),
    )
    with open(os.path.join(base, "README.txt"), "w") as f:  # not a recording: skipped
        f.write("three takes\n")
    deep = os.path.join(base, "a", "b", "c", "d")  # four levels down: beyond the search
    os.makedirs(deep)
    os.rename(fx.authors_folder(deep, frames), os.path.join(deep, "take"))
    return base


def test_a_dataset_root_gives_its_recordings_named_by_their_folders(root):
    # the recording four levels down is not taken, and the warning names it
    with pytest.warns(DatasetWarning, match="more than 3 folder levels.*a/b/c/d/take"):
        found = find_recordings(root)
    assert [name for name, _ in found] == ["kitchen/take_1", "kitchen/take_2", "office/take_1"]
    assert all(os.path.isdir(os.path.join(p, "rgb_png")) for _, p in found)
    with pytest.warns(DatasetWarning):
        assert expand_inputs([root]) == found
    with pytest.warns(DatasetWarning):  # a pattern that names the root is the root
        assert expand_inputs([root[:-1] + "?"]) == found
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert find_recordings(os.path.join(root, "kitchen")) == [
            ("take_1", found[0][1]), ("take_2", found[1][1])
        ]  # fmt: skip


def test_a_recording_is_itself_and_patterns_expand_sorted(root):
    take = os.path.join(root, "kitchen", "take_2")
    assert expand_inputs([take]) == [(None, take)]
    pattern = os.path.join(root, "*", "take_1")
    assert expand_inputs([pattern, take]) == [
        (None, os.path.join(root, "kitchen", "take_1")),
        (None, os.path.join(root, "office", "take_1")),
        (None, take),
    ]


def test_what_gives_no_recording_is_named(root, tmp_path):
    with pytest.raises(FileNotFoundError, match=r"--input '.*nothing\*': no file or folder"):
        expand_inputs([os.path.join(root, "nothing*")])
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="neither a recording nor a dataset root.*rgb_png"):
        expand_inputs([str(tmp_path / "empty")], "--recordings")
    assert expand_inputs([str(tmp_path / "missing")]) == [(None, str(tmp_path / "missing"))]


def test_sources_opened_from_a_root_carry_their_names(root):
    from types import SimpleNamespace

    from jaxrisk.cli.recordings import open_sources

    args = SimpleNamespace(
        input=[root], held_trajectory=None, held_pose=None, held_masks=None, camera_pose=None,
        intrinsics=None, depth=None, fps=10.0, depth_scale=None, tolerance=0.02,
        rgb_topic=None, depth_topic=None, info_topic=None,
    )  # fmt: skip
    with pytest.warns(DatasetWarning):
        sources, positions = open_sources(args)
    assert [s.name for s in sources] == ["kitchen/take_1", "kitchen/take_2", "office/take_1"]
    assert positions is None and all(len(s) == fx.T for s in sources)

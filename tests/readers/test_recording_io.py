"""One reader for .npz files and PNG/NPY directories; real and synthetic alike."""

import json

import numpy as np
import pytest

from jaxrisk.readers.recording import read_recording
from jaxrisk.world.demonstrator import recording
from jaxrisk.world.sim import World, WorldConfig
from jaxrisk.writers.recording import write_directory, write_npz


@pytest.fixture(scope="module")
def rec():
    world = World(WorldConfig(features=8, height=24, width=32, focal=28.0, frames=6, seed=2))
    return recording(world, 0)[0]


def test_npz_round_trip(rec, tmp_path):
    write_npz(tmp_path / "r.npz", rec)
    back = read_recording(tmp_path / "r.npz")
    for k in ("depth", "masks", "held", "object_features", "feature_grid", "rgb", "intrinsics"):
        np.testing.assert_array_equal(getattr(back, k), getattr(rec, k))
    assert back.categories == rec.categories


def test_directory_round_trip_in_millimetres(rec, tmp_path):
    write_directory(tmp_path / "r", rec)
    back = read_recording(tmp_path / "r")
    assert json.loads((tmp_path / "r" / "meta.json").read_text())["depth_unit"] == "mm"
    np.testing.assert_allclose(back.depth, rec.depth, atol=5e-4)  # millimetre rounding
    np.testing.assert_array_equal(back.masks, rec.masks)
    np.testing.assert_array_equal(back.rgb, rec.rgb)


def test_mismatched_frame_counts_name_the_file(rec, tmp_path):
    write_directory(tmp_path / "r", rec)
    (tmp_path / "r" / "masks" / "000019.png").unlink()
    with pytest.raises(ValueError, match=r"frames \[19\] are in .*r/depth but not .*r/masks"):
        read_recording(tmp_path / "r")
    (tmp_path / "r" / "masks" / "000003.png").unlink()  # a gap: never filled by a neighbour
    with pytest.raises(ValueError, match=r"r/masks: frame numbers jump from 2 .* to 4"):
        read_recording(tmp_path / "r")
    (tmp_path / "r" / "depth" / "000019.png").unlink()
    with pytest.raises(ValueError, match=r"r/depth: 19 frames, meta.json 'held' has 20"):
        read_recording(tmp_path / "r")
    np.savez(
        tmp_path / "bad.npz",
        depth=rec.depth,
        masks=rec.masks[:-1],
        intrinsics=rec.intrinsics,
        object_ids=rec.object_ids,
        categories=np.array(rec.categories),
        held=rec.held,
    )
    with pytest.raises(ValueError, match=r"bad.npz: masks shape .* does not match depth"):
        read_recording(tmp_path / "bad.npz")
    with pytest.raises(FileNotFoundError):
        read_recording(tmp_path / "none.npz")

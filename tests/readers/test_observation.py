"""An observation for a risk map: depth in its units (uint16 millimetres, float metres),
float millimetres refused as a unit mix-up, as the recording readers refuse them."""

import numpy as np
import pytest

from jaxrisk.readers.observation import metres, read_observation


def _save(path, depth):
    rng = np.random.default_rng(0)
    np.savez(path, features=rng.normal(size=(1, 3, 4, 8)).astype(np.float32), depth=depth,
             intrinsics=np.array([10.0, 10.0, 8.0, 6.0], np.float32))  # fmt: skip
    return str(path)


def test_depth_in_metres_and_millimetres(tmp_path):
    depth = np.full((1, 12, 16), 0.8, np.float32)
    got = read_observation(_save(tmp_path / "m.npz", depth))["depth"]
    np.testing.assert_array_equal(got, depth)
    mm = read_observation(_save(tmp_path / "mm.npz", (depth * 1000).astype(np.uint16)))["depth"]
    np.testing.assert_allclose(mm, depth, atol=1e-6)
    assert mm.dtype == np.float32


def test_float_millimetres_are_refused_naming_the_file_and_the_fix(tmp_path):
    depth = np.full((1, 12, 16), 800.0, np.float32)  # a table at 800 m: every risk "safe"
    with pytest.raises(ValueError, match=r"mm\.npz, depth frame 0: median valid depth 800 m"):
        read_observation(_save(tmp_path / "mm.npz", depth))
    with pytest.raises(ValueError, match="uint16 millimetres"):
        read_observation(_save(tmp_path / "mm.npz", depth))
    with pytest.raises(ValueError, match="depth is int64"):
        metres(np.ones((2, 3), np.int64), "x")
    far = np.where(np.arange(16) < 12, np.nan, 900.0) * np.ones((1, 12, 16))
    with pytest.raises(ValueError, match="median valid depth 900"):
        metres(far, "x")  # invalid pixels are data, not evidence either way
    assert metres(np.full((2, 12, 16), np.nan), "x").shape == (2, 12, 16)  # no valid pixel

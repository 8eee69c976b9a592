"""Trajectory segmentation, central objects and distances on a hand-made recording."""

import numpy as np
import pytest

from jaxrisk.readers.recording import Recording
from jaxrisk.train.trajectories import Trajectory, central_objects, distances, segment

F = 100.0  # fx = fy; cx = cy = 0: pixel (u, v) at depth z is ((u z)/F, (v z)/F, z)


def test_segment_maximal_runs():
    held = np.array([-1, 3, 3, 3, -1, 2, 2, 5, 5, 5, 5, -1, 3])
    assert segment(held) == [Trajectory(1, 4, 3), Trajectory(5, 7, 2), Trajectory(7, 11, 5)]
    assert segment(held, min_frames=3) == [Trajectory(1, 4, 3), Trajectory(7, 11, 5)]


def square(mask, r, c, oid, size=2):
    mask[r : r + size, c : c + size] = oid


@pytest.fixture
def rec():
    """Held object 1 slides from column 0 to column 16 along rows 0-1 at depth 1 (1 px =
    1 cm); object 2 sits 3 cm beside the path (central), object 3 26 cm away (not)."""
    t, h, w = 5, 30, 20
    depth = np.ones((t, h, w), np.float32)
    masks = np.zeros((t, h, w), np.int32)
    for f in range(t):
        square(masks[f], 0, 4 * f, 1)
        square(masks[f], 3, 8, 2)
        square(masks[f], 26, 8, 3)
    # invalid depth inside the held object's and object 2's masks: must be ignored
    depth[:, 3, 9] = 0.0
    depth[1, 1, 4] = np.nan
    return Recording(
        depth=depth,
        masks=masks,
        intrinsics=np.array([F, F, 0, 0], np.float32),
        object_ids=np.array([0, 1, 2, 3]),
        categories=("table", "cup", "laptop", "book"),
        held=np.array([1, 1, 1, 1, 1]),
    )


def test_central_objects_and_distances(rec):
    (traj,) = segment(rec.held)
    assert central_objects(rec, traj, radius=0.1, support=frozenset({"table"})) == [2]
    d = distances(rec, traj, 2)
    # centroids from valid pixels only: object 2 at rows 3-4, columns 8-9 minus the
    # zero-depth pixel (3, 9) → (u, v) = (8, 3), (8, 4), (9, 4) → mean (25/3, 11/3)
    obj2 = np.array([25 / 3, 11 / 3]) / F
    for f in range(5):
        cols = [4 * f, 4 * f + 1]
        pix = [(0, cols[0]), (0, cols[1]), (1, cols[0]), (1, cols[1])]
        if f == 1:
            pix.remove((1, 4))  # NaN depth
        held = np.array([np.mean([p[1] for p in pix]), np.mean([p[0] for p in pix])]) / F
        np.testing.assert_allclose(d[f], np.linalg.norm(held - obj2), rtol=1e-6)


def test_distances_nan_where_an_object_is_not_seen(rec):
    rec.masks[2][rec.masks[2] == 2] = 0
    d = distances(rec, Trajectory(0, 5, 1), 2)
    assert np.isnan(d[2]) and np.isfinite(d[[0, 1, 3, 4]]).all()


def test_recording_validation_names_the_problem():
    ok = dict(
        depth=np.ones((3, 4, 4), np.float32),
        masks=np.zeros((3, 4, 4), np.int32),
        intrinsics=np.ones(4),
        object_ids=np.array([0, 1]),
        categories=("a", "b"),
        held=np.zeros(3, np.int32),
    )
    with pytest.raises(ValueError, match="rec.npz: held has 2 frames, depth 3"):
        Recording(**{**ok, "held": np.zeros(2, np.int32)}, source="rec.npz")
    with pytest.raises(ValueError, match=r"masks shape \(2, 4, 4\) does not match"):
        Recording(**{**ok, "masks": np.zeros((2, 4, 4), np.int32)})
    with pytest.raises(ValueError, match="frame 1 holds unknown object id 7"):
        Recording(**{**ok, "held": np.array([0, 7, 0])})
    with pytest.raises(ValueError, match="rgb has 2 frames, depth has 3"):
        Recording(**{**ok, "rgb": np.zeros((2, 4, 4, 3), np.uint8)})


def test_pairs_from_support_surfaces_alone_are_no_training_data(rec):
    """With no object near the path (the laptop beside it removed), only the
    table's "safe at any distance" pairs would remain: building pairs is refused, naming
    the depth unit and the masks, rather than training on nothing learned."""
    from jaxrisk.train.dataset import build_pairs

    masks = rec.masks.copy()
    masks[masks == 2] = 0  # the laptop beside the path is gone: table (id 0) there
    far = Recording(
        depth=rec.depth, masks=masks, intrinsics=rec.intrinsics, object_ids=rec.object_ids,
        categories=rec.categories, held=rec.held,
        object_features=np.random.default_rng(0).normal(size=(5, 4, 8)).astype(np.float32),
    )  # fmt: skip
    with pytest.raises(ValueError, match="no trajectory pair with a measured distance CDF"):
        build_pairs([far], max_distance=0.5, progress=False)

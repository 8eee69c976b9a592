"""The Rerun writer on its own: paths refused before any work, a failed run leaving the
previous file, class ids and colours, merged files — read back with Rerun's reader."""

import os

import numpy as np
import pytest

pytest.importorskip("rerun")

from jaxrisk.core.prior import MISSING_PAIR, NO_REASON, UNKNOWN_OBJECT  # noqa: E402
from jaxrisk.readers.rerun_file import read_rrd  # noqa: E402
from jaxrisk.storage.shipped import default_bundle  # noqa: E402
from jaxrisk.writers import rerun_log as rl  # noqa: E402


def _frames(log, rec: str, n: int) -> None:
    for f in range(n):
        log.frame(
            rec,
            f,
            f / 10,
            depth=np.where(np.eye(4, 5) > 0, np.nan, 1.0),
            intrinsics=[5.0, 5.0, 2.5, 2.0],
            risk=np.full((1, 4, 5), 0.5),
            reason=np.full((1, 4, 5), MISSING_PAIR),
            category=np.zeros((4, 5), int),
            values=[0.1 * f],
            values_valid=[f != 1],  # an invalid frame is not logged
        )


def test_frames_values_and_time_read_back(tmp_path):
    path = tmp_path / "a.rrd"
    with rl.RerunLog(path, default_bundle(), ["solo cup"]) as log:
        _frames(log, "kitchen/take 1", 3)
    got = read_rrd(path)
    values = got["/kitchen/take_1/values/solo_cup"]
    assert [r["frame"] for r in values] == [0, 2] and values[1]["Scalars:scalars"] == [0.2]
    assert values[1]["time"] == 200_000_000  # nanoseconds
    assert len(got["/kitchen/take_1/camera/depth"]) == 3
    assert not [p for p in os.listdir(tmp_path) if ".tmp" in p]


def test_class_ids_leave_room_for_the_special_ids():
    ids = np.array([[0, 5, NO_REASON], [MISSING_PAIR, UNKNOWN_OBJECT, 2]])
    ok = np.array([[True, True, True], [True, True, False]])
    np.testing.assert_array_equal(
        rl.reason_classes(ids, ok), [[4, 9, 3], [2, 1, rl.NO_DEPTH_CLASS]]
    )
    np.testing.assert_array_equal(rl.category_classes(np.array([-1, 0, 7]), [1, 1, 0]), [1, 2, 0])
    colours = rl.risk_colours(np.array([0.0, 1.0, np.nan]))
    assert colours.shape == (3, 3) and colours.dtype == np.uint8
    assert colours[0, 2] > colours[0, 0] and colours[1, 0] > colours[1, 2]  # blue … red


def test_bad_paths_are_refused_and_a_failed_run_keeps_the_old_file(tmp_path):
    for bad, match in (
        (tmp_path / "x.txt", "ending in .rrd"),
        (tmp_path / "none" / "x.rrd", "no folder"),
    ):
        with pytest.raises((ValueError, FileNotFoundError), match=match):
            rl.check_rrd_path(str(bad))
    (tmp_path / "d.rrd").mkdir()
    with pytest.raises(ValueError, match="is a directory"):
        rl.check_rrd_path(str(tmp_path / "d.rrd"))
    path = tmp_path / "kept.rrd"
    path.write_bytes(b"previous")
    with pytest.raises(RuntimeError), rl.RerunLog(path, default_bundle(), ["knife"]) as log:
        _frames(log, "r", 2)
        raise RuntimeError("the run fails half way")
    assert path.read_bytes() == b"previous" and sorted(os.listdir(tmp_path)) == [
        "d.rrd",
        "kept.rrd",
    ]


def test_merged_files_hold_every_recording(tmp_path):
    parts = []
    for name in ("a", "b"):
        parts.append(tmp_path / f"{name}.rrd")
        with rl.RerunLog(parts[-1], default_bundle(), ["knife"]) as log:
            _frames(log, name, 2)
    rl.merge_rrd(parts, tmp_path / "all.rrd")
    got = read_rrd(tmp_path / "all.rrd")
    assert len(got["/a/camera/risk/knife"]) == len(got["/b/camera/risk/knife"]) == 2


def test_an_interrupted_process_leaves_no_temporary_recording(tmp_path):
    from jaxrisk.writers.atomic import discard_in_flight

    log = rl.RerunLog(tmp_path / "x.rrd", default_bundle(), ["knife"])
    _frames(log, "r", 1)
    log.stream.flush()
    assert [p for p in os.listdir(tmp_path) if ".tmp" in p]  # being written
    discard_in_flight()  # what Ctrl-C's immediate exit runs
    assert os.listdir(tmp_path) == []
    log.discard()


def test_map_points_carry_their_ball_radius_and_never_safe_ones_the_range(tmp_path):
    """``RerunLog.risk_map``: each point's radius is its α-ball radius; a point never safe
    within the likelihood's range (radius inf) is drawn at the range D, never with a
    negative or zero radius that would hide the most dangerous points (a point safe even at
    contact has radius 0: no ball)."""
    import jaxrisk
    from jaxrisk.maps import buffer_radii, map_point_fields

    bundle = default_bundle()
    rng = np.random.default_rng(3)
    cents = np.asarray(bundle.object_lut.centroids)
    feats = cents[rng.integers(0, len(cents), size=(3, 4))].astype(np.float32)
    depth = rng.uniform(0.4, 1.2, size=(9, 12)).astype(np.float32)
    held = jaxrisk.held_objects(bundle, ["solo cup"])
    K = np.array([10.0, 10.0, 6.0, 4.5], np.float32)
    rmap = jaxrisk.build_risk_map(bundle, feats, depth, held, intrinsics=K)
    for alpha in (0.7, 0.99):  # 0.99: no point of this scene is ever that safe within D
        path = tmp_path / f"map{alpha}.rrd"
        with rl.RerunLog(path, bundle, ["solo cup"]) as log:
            log.risk_map(rmap, alpha=alpha)
        got = read_rrd(path)["/world/map/solo_cup"][0]
        radii = np.asarray(got["Points3D:radii"], np.float64)
        want = map_point_fields(rmap, held=0, buffer=buffer_radii(rmap, alpha))["radius"]
        D = float(rmap.max_distance)
        assert radii.shape == want.shape and np.all(radii >= 0)
        never = ~np.isfinite(want)
        np.testing.assert_allclose(radii[never], D, rtol=1e-6)
        np.testing.assert_allclose(radii[~never], np.minimum(want[~never], D), rtol=1e-6)
        assert np.all(radii <= D * (1 + 1e-6))  # a ball past the range is drawn at the range
        if alpha > 0.9:
            assert never.all()

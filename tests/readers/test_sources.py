"""Every recording kind opens to the same frames, depth in metres and intrinsics."""

import json
import os
import shutil

import numpy as np
import pytest

from jaxrisk.readers.frames import numbered_files
from jaxrisk.readers.intrinsics import parse, read_intrinsics
from jaxrisk.readers.sources import open_recording, recording_kind
from tests import sources_fixtures as fx


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    root = str(tmp_path_factory.mktemp("sources"))
    f = fx.frames()
    paths = dict(
        folder=fx.authors_folder(root, f),
        arrays=fx.authors_arrays(root, f),
        extract=fx.authors_extract(root, f),
        tum=fx.tum(root, f),
    )
    paths["video"], paths["video_depth"] = fx.video(root, f)
    paths["npz"], paths["dir"] = fx.project(root, f)
    pytest.importorskip("rosbags")
    paths["bag"] = fx.bag(root, f)
    return root, f, paths


def _same_depth(got, want):
    np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
    np.testing.assert_allclose(np.nan_to_num(got), np.nan_to_num(want), atol=1e-6)


def test_authors_folder_matches_by_number_and_applies_the_valid_mask(made):
    _, f, p = made
    src = open_recording(p["folder"], fps=10)
    assert (src.kind, len(src), src.size) == ("authors-folder", fx.T, (fx.H, fx.W))
    np.testing.assert_array_equal(src.numbers, fx.FIRST + np.arange(fx.T))
    np.testing.assert_allclose(src.stamps, (fx.FIRST + np.arange(fx.T)) / 10)
    np.testing.assert_allclose(src.intrinsics, fx.K)
    chunk = src.read()
    np.testing.assert_array_equal(chunk.rgb, f["rgb"])
    _same_depth(chunk.depth, fx.expected_depth(f))
    assert src.name == "scene" and "intrinsics.json" in src.conventions["intrinsics"]
    # the rgb_png folder itself opens the scene; chunks cover every frame once
    assert [len(c) for c in open_recording(os.path.join(p["folder"], "rgb_png")).chunks(3)] == [
        3,
        1,
    ]


def test_arrays_extract_tum_and_project_give_the_same_frames(made):
    _, f, p = made
    want = fx.expected_depth(f, use_mask=False)
    for key in ("arrays", "tum"):
        src = open_recording(p[key])
        chunk = src.read()
        np.testing.assert_array_equal(chunk.rgb, f["rgb"])
        _same_depth(chunk.depth, want)
        np.testing.assert_allclose(
            src.intrinsics, fx.K if key == "arrays" else [525, 525, 319.5, 239.5]
        )
    ex = open_recording(p["extract"])
    assert len(ex) == fx.T - 1 and len(ex.dropped) == 1 and "rgb message 2" in ex.dropped[0]
    np.testing.assert_array_equal(ex.numbers, [0, 1, 3])
    chunk = ex.read()
    np.testing.assert_array_equal(chunk.rgb, f["rgb"][[0, 1, 3]])  # BGR in the file
    _same_depth(chunk.depth, want[[0, 1, 3]])
    np.testing.assert_allclose(chunk.stamps, 1.0 + np.array([0, 1, 3]) * 0.1)
    for key in ("npz", "dir"):
        src = open_recording(p[key])
        assert src.has_held and src.kind == "project"
        chunk = src.read()
        np.testing.assert_array_equal(chunk.rgb, f["rgb"])
        held = np.zeros((fx.H, fx.W), bool)
        held[8:16, 8:16] = True
        expect = fx.expected_depth(f)
        expect[:3, held] = np.nan  # the held object is not part of the scene
        _same_depth(chunk.depth, expect)
        assert np.isfinite(chunk.held_position[:3]).all() and np.isnan(chunk.held_position[3]).all()


def test_video_with_a_depth_folder(made):
    _, f, p = made
    src = open_recording(p["video"], depth=p["video_depth"], intrinsics=",".join(map(str, fx.K)))
    assert (src.kind, len(src), src.size) == ("video", fx.T, (fx.H, fx.W))
    np.testing.assert_allclose(src.stamps, np.arange(fx.T) / 10)
    chunk = src.read()
    assert np.abs(chunk.rgb.astype(int) - f["rgb"]).mean() < 12  # lossy codec
    _same_depth(chunk.depth, fx.expected_depth(f, use_mask=False))
    later = src.read(2, 4)  # a seek decodes from the start: the same frames
    np.testing.assert_array_equal(later.rgb, chunk.rgb[2:])
    no_depth = open_recording(p["video"])
    assert not no_depth.has_depth and no_depth.intrinsics is None


def test_ros2_bag_pairs_by_stamp_and_reports_the_dropped_frame(made):
    _, f, p = made
    src = open_recording(p["bag"])
    assert src.kind == "ros2-bag" and len(src) == fx.T - 1
    assert len(src.dropped) == 1 and "message 1" in src.dropped[0]
    np.testing.assert_allclose(src.intrinsics, fx.K)
    chunk = src.read()
    keep = [0, 2, 3]
    np.testing.assert_array_equal(chunk.rgb, f["rgb"][keep])
    _same_depth(chunk.depth, fx.expected_depth(f, use_mask=False)[keep])  # NaN → invalid
    np.testing.assert_allclose(chunk.stamps, 2.0 + np.array(keep) * 0.066)
    np.testing.assert_array_equal(src.read(1).rgb, f["rgb"][keep[1:]])
    with pytest.raises(ValueError, match="no topic '/nope'"):
        open_recording(p["bag"], rgb_topic="/nope")
    with pytest.raises(ValueError, match="is a ros2-bag recording"):
        open_recording(p["bag"], depth=p["video_depth"])


def test_misnumbered_and_mixed_folders_fail_naming_the_files(made, tmp_path):
    root, _, p = made
    bad = tmp_path / "scene"
    shutil.copytree(p["folder"], bad)
    os.remove(bad / "depth_png_mm" / "000102.png")
    with pytest.raises(ValueError, match=r"jump from 101 \(000101.png\) to 103"):
        open_recording(str(bad))
    shutil.copy(bad / "depth_png_mm" / "000101.png", bad / "depth_png_mm" / "000102.png")
    shutil.copy(bad / "rgb_png" / "000101.png", bad / "rgb_png" / "101.png")
    with pytest.raises(ValueError, match="'000101.png' and '101.png' both have frame number 101"):
        open_recording(str(bad))
    os.remove(bad / "rgb_png" / "101.png")
    shutil.copy(bad / "rgb_png" / "000101.png", bad / "rgb_png" / "000104.jpg")
    with pytest.raises(ValueError, match=r"mixed types \['.jpg', '.png'\]"):
        open_recording(str(bad))
    os.remove(bad / "rgb_png" / "000104.jpg")
    os.remove(bad / "rgb_png" / "000103.png")
    with pytest.raises(ValueError, match=r"frames \[103\] are in depth_png_mm but not"):
        open_recording(str(bad))
    # an evenly subsampled folder is fine: numbers 0, 5, 10
    sub = tmp_path / "sub"
    sub.mkdir()
    for n in (0, 5, 10):
        shutil.copy(bad / "rgb_png" / "000100.png", sub / f"frame_{n}.png")
    assert numbered_files(str(sub))[0].tolist() == [0, 5, 10]


def test_kinds_and_errors(made, tmp_path):
    root, _, p = made
    assert recording_kind(p["bag"]) == "ros2-bag"
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="not a recording folder"):
        open_recording(str(tmp_path / "empty"))
    (tmp_path / "x.txt").write_text("hi")
    with pytest.raises(ValueError, match="not a recording"):
        open_recording(str(tmp_path / "x.txt"))
    with pytest.raises(FileNotFoundError):
        open_recording(str(tmp_path / "missing.mp4"))
    (tmp_path / "broken.mp4").write_bytes(b"not a video")
    with pytest.raises(ValueError, match="cannot open as a video"):
        open_recording(str(tmp_path / "broken.mp4"))
    big = '{"K": [[60, 0, 32], [0, 60, 24], [0, 0, 1]], "width": 64, "height": 48}'
    (tmp_path / "big.json").write_text(big)
    with pytest.raises(
        ValueError, match="intrinsics are for 64×48 images but the frames are 32×24"
    ):
        open_recording(p["folder"], intrinsics=str(tmp_path / "big.json"))


def test_intrinsics_forms(tmp_path):
    np.testing.assert_allclose(parse("1,2,3,4"), [1, 2, 3, 4])
    np.testing.assert_allclose(parse([[5, 0, 1], [0, 6, 2], [0, 0, 1]]), [5, 6, 1, 2])
    with pytest.raises(ValueError, match="fx, fy must be positive"):
        parse([0, 1, 2, 3])
    (tmp_path / "k.json").write_text('{"fx": 1, "fy": 2, "cx": 3, "cy": 4, "W": 8, "H": 6}')
    k, size = read_intrinsics(str(tmp_path / "k.json"))
    assert k.tolist() == [1, 2, 3, 4] and size == (6, 8)
    (tmp_path / "bad.json").write_text('{"focal": 3}')
    with pytest.raises(ValueError, match="no intrinsics in it"):
        read_intrinsics(str(tmp_path / "bad.json"))
    with pytest.raises(FileNotFoundError):
        read_intrinsics("nope/k.json")


def test_held_positions_from_pose_streams(made, tmp_path):
    from jaxrisk.readers.poses import WithHeldPoses, camera_poses, in_camera, read_stream

    _, _, p = made
    # a camera 1 m behind the world origin along z, axes aligned with the world's
    T = np.eye(4)
    T[2, 3] = -1.0
    (tmp_path / "camera.json").write_text(json.dumps({"T_world_camera": T.tolist()}))
    src = WithHeldPoses(
        open_recording(p["bag"]),
        read_stream("/mocap/cup", p["bag"]),
        camera_poses(str(tmp_path / "camera.json")),
    )
    got = src.read().held_position
    want = np.array([fx.HELD_WORLD(i) for i in (0, 2, 3)]) + [0, 0, 1.0]
    np.testing.assert_allclose(got, want, atol=1e-6)
    assert "static camera pose" in src.conventions["held"]
    # a ROS body-frame camera (x forward, y left, z up) at the origin: a point 1 m ahead
    # and 0.2 m to its left is at x = −0.2 (right is +x), z = 1 in the optical frame
    np.testing.assert_allclose(
        in_camera(np.array([[1.0, 0.2, 0.0]]), np.eye(4), "ros"), [[-0.2, 0, 1]]
    )
    # poses matched by time: no pose near a frame → NaN (invalid), never a guess
    (tmp_path / "late.csv").write_text("t,x,y,z\n100.0,0,0,1\n")
    with pytest.raises(ValueError, match="no held pose within"):
        WithHeldPoses(open_recording(p["bag"]), read_stream(str(tmp_path / "late.csv")), T)
    with pytest.raises(FileNotFoundError, match="not a topic of a ROS 2 bag input"):
        read_stream("/mocap/cup", None)  # a topic given for a recording that is no bag
    with pytest.raises(ValueError, match="frames have no time stamps"):
        WithHeldPoses(open_recording(p["folder"]), read_stream(str(tmp_path / "late.csv")), T)


def test_automatic_masks(tmp_path):
    import cv2

    from jaxrisk.readers.observation import auto_mask

    img = np.full((40, 50, 3), 255, np.uint8)
    img[10:25, 20:35] = (30, 120, 200)
    cv2.imwrite(str(tmp_path / "cup.png"), img)
    mask = auto_mask(str(tmp_path / "cup.png"))
    want = np.zeros((40, 50), bool)
    want[10:25, 20:35] = True
    np.testing.assert_array_equal(mask, want)
    rgba = np.zeros((40, 50, 4), np.uint8)
    rgba[5:9, 5:9] = (1, 2, 3, 255)
    cv2.imwrite(str(tmp_path / "alpha.png"), rgba)
    assert auto_mask(str(tmp_path / "alpha.png")).sum() == 16
    noisy = np.random.default_rng(0).integers(0, 256, (40, 50, 3), dtype=np.uint8)
    cv2.imwrite(str(tmp_path / "photo.png"), noisy)
    with pytest.raises(ValueError, match="no uniform background.*give --held-mask"):
        auto_mask(str(tmp_path / "photo.png"))


def test_held_masks_by_frame_number(made, tmp_path):
    from jaxrisk.readers.sources import WithHeldMasks, mask_centroid

    _, f, p = made
    masks = tmp_path / "held"
    for i in range(fx.T):
        m = np.zeros((fx.H, fx.W), np.uint8)
        if i != 2:
            m[4:10, 10:20] = 255  # the held cup; not visible in frame 2
        fx.png(str(masks / f"mask_{fx.FIRST + i}.png"), m)
    src = WithHeldMasks(open_recording(p["folder"]), str(masks))
    chunk = src.read()
    inside = np.zeros((fx.H, fx.W), bool)
    inside[4:10, 10:20] = True
    depth = fx.expected_depth(f)
    np.testing.assert_allclose(chunk.held_position[0], mask_centroid(depth[0], inside, fx.K))
    assert np.isnan(chunk.held_position[2]).all() and np.isfinite(chunk.held_position[3]).all()
    assert np.isnan(chunk.depth[0][inside]).all() and np.isfinite(chunk.depth[2][5, 12])
    os.remove(masks / f"mask_{fx.FIRST + 3}.png")
    with pytest.raises(ValueError, match=r"frames \[103\] are in"):
        WithHeldMasks(open_recording(p["folder"]), str(masks))


def test_an_8_bit_depth_picture_is_refused(made, tmp_path):
    _, _, p = made
    bad = tmp_path / "scene"
    shutil.copytree(p["folder"], bad)
    fx.png(str(bad / "depth_png_mm" / "000101.png"), np.full((fx.H, fx.W), 80, np.uint8))
    src = open_recording(str(bad))
    with pytest.raises(ValueError, match=r"000101.png: depth is uint8 .* one channel of 16-bit"):
        src.read()

"""Tiny recordings in every format jaxrisk reads, written here from one set of frames."""

import json
import os

import cv2
import numpy as np

from jaxrisk.readers.recording import Recording
from jaxrisk.writers.recording import write_directory, write_npz

T, H, W = 4, 24, 32
K = np.array([30.0, 31.0, 16.0, 12.0], np.float32)
FIRST = 100  # authors' frame numbers start here: matched by number, not position


def HELD_WORLD(i: int) -> tuple[float, float, float]:  # noqa: N802
    """The mocap position of the held cup in the bag at frame ``i`` (world frame, m)."""
    return 0.1 * i, 0.05, 0.6


def frames(seed: int = 0) -> dict:
    """RGB [T, H, W, 3] in blocks (survive lossy video), depth in whole mm, a validity mask."""
    rng = np.random.default_rng(seed)
    blocks = rng.integers(0, 256, (T, H // 8, W // 8, 3), dtype=np.uint8)
    rgb = np.repeat(np.repeat(blocks, 8, axis=1), 8, axis=2)
    depth = rng.integers(400, 1500, (T, H, W)).astype(np.float32) / 1000.0
    depth[:, 0, :] = 0.0  # no depth on the first row
    valid = np.ones((T, H, W), bool)
    valid[:, :, :3] = False  # masked out by the recording's validity mask
    return dict(rgb=rgb, depth=depth, valid=valid)


def expected_depth(f: dict, use_mask: bool = True) -> np.ndarray:
    """The common form: metres with NaN where invalid."""
    d = f["depth"].copy()
    d[d <= 0] = np.nan
    if use_mask:
        d[~f["valid"]] = np.nan
    return d


def png(path, image) -> None:
    os.makedirs(os.path.dirname(path), exist_ok=True)
    assert cv2.imwrite(str(path), image)


def intrinsics_json(path) -> None:
    fx, fy, cx, cy = K.tolist()
    doc = {"K": [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], "width": W, "height": H}
    with open(path, "w") as fh:
        json.dump(doc, fh)


def authors_folder(root, f: dict) -> str:
    scene = os.path.join(root, "scene")
    for i in range(T):
        n = f"{FIRST + i:06d}.png"
        png(os.path.join(scene, "rgb_png", n), f["rgb"][i][..., ::-1])
        mm = np.round(f["depth"][i] * 1000).astype(np.uint16)
        png(os.path.join(scene, "depth_png_mm", n), mm)
        png(os.path.join(scene, "depth_valid_mask", n), f["valid"][i].astype(np.uint8) * 255)
    intrinsics_json(os.path.join(scene, "intrinsics.json"))
    return scene


def authors_arrays(root, f: dict) -> str:
    folder = os.path.join(root, "arrays")
    os.makedirs(folder)
    np.save(os.path.join(folder, "color.npy"), f["rgb"])
    np.save(os.path.join(folder, "depth.npy"), f["depth"])
    intrinsics_json(os.path.join(folder, "camera_intrinsics.json"))
    return folder


def authors_extract(root, f: dict, drop: int = 2) -> str:
    """Their read_bag.py output; the depth message nearest rgb frame ``drop`` is missing."""
    folder = os.path.join(root, "extract")
    os.makedirs(folder)
    stamps = (1_000_000_000 + np.arange(T) * 100_000_000).astype(np.int64)  # 10 Hz, ns
    keep = [i for i in range(T) if i != drop]
    np.savez(os.path.join(folder, "rgb_data.npz"), timestamps=stamps, data=f["rgb"][..., ::-1])
    np.savez(
        os.path.join(folder, "depth_data.npz"),
        timestamps=stamps[keep] + 3_000_000,  # 3 ms after the colour frame
        data=f["depth"][keep],
    )
    fx, fy, cx, cy = K.tolist()
    info = {"width": W, "height": H, "K": [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], "D": [0] * 5}
    with open(os.path.join(folder, "camera_info.json"), "w") as fh:
        json.dump({"timestamps": stamps[:1].tolist(), "data": [info]}, fh)
    return folder


def video(root, f: dict) -> tuple[str, str]:
    """An mp4 (OpenCV's mp4v writer) and a numbered depth folder (uint16 mm)."""
    path = os.path.join(root, "clip.mp4")
    writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"mp4v"), 10.0, (W, H))
    assert writer.isOpened()
    for i in range(T):
        writer.write(np.ascontiguousarray(f["rgb"][i][..., ::-1]))
    writer.release()
    depth_dir = os.path.join(root, "clip_depth")
    for i in range(T):
        png(
            os.path.join(depth_dir, f"depth_{i:04d}.png"),
            np.round(f["depth"][i] * 1000).astype(np.uint16),
        )
    return path, depth_dir


def tum(root, f: dict) -> str:
    folder = os.path.join(root, "tum")
    lines = {"rgb": ["# color images"], "depth": ["# depth maps"]}
    for i in range(T):
        t = 1305031102.0 + i / 30
        png(os.path.join(folder, "rgb", f"{t:.6f}.png"), f["rgb"][i][..., ::-1])
        raw = np.round(f["depth"][i] * 5000).astype(np.uint16)
        png(os.path.join(folder, "depth", f"{t + 0.005:.6f}.png"), raw)
        lines["rgb"].append(f"{t:.6f} rgb/{t:.6f}.png")
        lines["depth"].append(f"{t + 0.005:.6f} depth/{t + 0.005:.6f}.png")
    for name, text in lines.items():
        with open(os.path.join(folder, f"{name}.txt"), "w") as fh:
            fh.write("\n".join(text) + "\n")
    return folder


def bag(root, f: dict, drop: int = 1) -> str:
    """A ROS 2 bag (rosbags' writer): PNG CompressedImage colour, 32FC1 depth with NaN for
    invalid pixels, CameraInfo; the depth message of frame ``drop`` is missing."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    m = ts.types
    path = os.path.join(root, "bag")
    stamp = lambda ns: m["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)  # noqa: E731
    header = lambda ns: m["std_msgs/msg/Header"](stamp=stamp(ns), frame_id="zed")  # noqa: E731
    with Writer(path, version=8) as w:
        rgb_c = w.add_connection(
            "/zed/zed_node/rgb/image_rect_color/compressed",
            "sensor_msgs/msg/CompressedImage",
            typestore=ts,
        )
        depth_c = w.add_connection(
            "/zed/zed_node/depth/depth_registered", "sensor_msgs/msg/Image", typestore=ts
        )
        info_c = w.add_connection(
            "/zed/zed_node/rgb/camera_info", "sensor_msgs/msg/CameraInfo", typestore=ts
        )
        pose_c = w.add_connection("/mocap/cup", "geometry_msgs/msg/PoseStamped", typestore=ts)
        fx, fy, cx, cy = K.astype(np.float64).tolist()
        for i in range(T):
            ns = 2 * 10**9 + i * 66_000_000
            ok, data = cv2.imencode(".png", f["rgb"][i][..., ::-1])
            msg = m["sensor_msgs/msg/CompressedImage"](
                header=header(ns), format="png", data=data.ravel()
            )
            w.write(rgb_c, ns + 1000, ts.serialize_cdr(msg, msg.__msgtype__))
            if i != drop:
                d = expected_depth(f, use_mask=False)[i].astype("<f4")
                img = m["sensor_msgs/msg/Image"](
                    header=header(ns + 4_000_000),
                    height=H,
                    width=W,
                    encoding="32FC1",
                    is_bigendian=0,
                    step=W * 4,
                    data=d.view(np.uint8).ravel(),
                )
                w.write(depth_c, ns + 5_000_000, ts.serialize_cdr(img, img.__msgtype__))
            if i == 0:
                info = m["sensor_msgs/msg/CameraInfo"](
                    header=header(ns),
                    height=H,
                    width=W,
                    distortion_model="plumb_bob",
                    d=np.zeros(5),
                    k=np.array([fx, 0, cx, 0, fy, cy, 0, 0, 1.0]),
                    r=np.eye(3).ravel(),
                    p=np.zeros(12),
                    binning_x=0,
                    binning_y=0,
                    roi=m["sensor_msgs/msg/RegionOfInterest"](
                        x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
                    ),
                )
                w.write(info_c, ns, ts.serialize_cdr(info, info.__msgtype__))
            x, y, z = HELD_WORLD(i)
            pose = m["geometry_msgs/msg/PoseStamped"](
                header=header(ns + 1_000_000),
                pose=m["geometry_msgs/msg/Pose"](
                    position=m["geometry_msgs/msg/Point"](x=x, y=y, z=z),
                    orientation=m["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                ),
            )
            w.write(pose_c, ns + 2_000_000, ts.serialize_cdr(pose, pose.__msgtype__))
    return path


def project(root, f: dict) -> tuple[str, str]:
    """The project's own format, as .npz and as a folder; object 1 is held in frames 0–2."""
    masks = np.zeros((T, H, W), np.int32)
    masks[:, 8:16, 8:16] = 1
    depth = f["depth"].copy()
    depth[~f["valid"]] = 0.0
    rec = Recording(
        depth=depth,
        masks=masks,
        intrinsics=K,
        object_ids=np.array([1], np.int32),
        categories=("solo cup",),
        held=np.array([1, 1, 1, -1], np.int32),
        rgb=f["rgb"],
    )
    write_npz(os.path.join(root, "rec.npz"), rec)
    write_directory(os.path.join(root, "rec_dir"), rec)
    return os.path.join(root, "rec.npz"), os.path.join(root, "rec_dir")

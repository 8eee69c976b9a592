"""Held-object positions from pose streams: world-frame poses → the camera frame.

Convention: a pose is the transform **from its body frame to the world** (ROS
``PoseStamped`` / ``TransformStamped`` semantics: position t and orientation q, quaternion
``(x, y, z, w)``). The camera pose ``T_wc`` maps camera points into the world, so a world
point p is at ``p_c = R_wcᵀ (p − t_wc)`` in the camera. jaxrisk's camera frame is the
optical one (x right, y down, z forward); a camera pose given for a ROS body frame
(x forward, y left, z up, e.g. ``zed_camera_link``) needs ``camera_frame="ros"``, which
applies the fixed body → optical rotation.

Pose streams come from a ROS 2 bag topic (``PoseStamped`` or ``TransformStamped``), the
original authors' ``pose_data.npz`` (``timestamps`` ns, ``positions``, ``orientations``
xyzw), or a CSV ``t,x,y,z[,qx,qy,qz,qw]`` (seconds, metres); a static camera pose is a 4 × 4
matrix (``.npy`` or JSON ``{"T_world_camera": [[...]]}`` / a bare nested list).
"""

import os
from dataclasses import dataclass, replace

import numpy as np

from jaxrisk.readers.arrays import NpzArrays, load_npy, nearest_pairs
from jaxrisk.readers.frames import FrameSource
from jaxrisk.readers.tables import read_json

ROS_TO_OPTICAL = np.array([[0, -1, 0], [0, 0, -1], [1, 0, 0]], np.float64)


@dataclass(frozen=True)
class PoseStream:
    """Time-stamped poses: ``stamps [n]`` s, ``positions [n, 3]``, ``quaternions [n, 4]``."""

    stamps: np.ndarray
    positions: np.ndarray
    quaternions: np.ndarray
    source: str

    def at(self, times: np.ndarray, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
        """Nearest pose index per time and whether it is within ``tolerance`` seconds."""
        return nearest_pairs(np.asarray(times, np.float64), self.stamps, tolerance)


def rotation(q: np.ndarray) -> np.ndarray:
    """Unit quaternions ``[..., 4]`` (x, y, z, w) → rotation matrices ``[..., 3, 3]``."""
    q = np.asarray(q, np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def in_camera(points: np.ndarray, camera: np.ndarray, camera_frame: str = "optical"):
    """World points ``[n, 3]`` → camera-frame points, given ``T_wc`` ``[n, 4, 4]`` or ``[4, 4]``."""
    if camera_frame not in ("optical", "ros"):
        raise ValueError(f"camera_frame must be 'optical' or 'ros', got {camera_frame!r}")
    camera = np.broadcast_to(np.asarray(camera, np.float64), (len(points), 4, 4))
    local = np.einsum("nji,nj->ni", camera[:, :3, :3], points - camera[:, :3, 3])
    return local @ ROS_TO_OPTICAL.T if camera_frame == "ros" else local


def matrices(stream: PoseStream) -> np.ndarray:
    """``[n, 4, 4]`` transforms of a stream."""
    out = np.tile(np.eye(4), (len(stream.stamps), 1, 1))
    out[:, :3, :3] = rotation(stream.quaternions)
    out[:, :3, 3] = stream.positions
    return out


def read_static_pose(path: str) -> np.ndarray:
    """A 4 × 4 camera-to-world matrix from ``.npy`` or JSON."""
    if path.endswith(".npy"):
        m = load_npy(path)
    else:
        doc = read_json(path)
        m = np.asarray(doc.get("T_world_camera", doc) if isinstance(doc, dict) else doc, float)
    m = np.asarray(m, np.float64)
    if m.shape != (4, 4) or not np.all(np.isfinite(m)) or not np.allclose(m[3], [0, 0, 0, 1]):
        raise ValueError(f"{path}: expected a finite 4 × 4 rigid transform, got shape {m.shape}")
    if not np.allclose(m[:3, :3] @ m[:3, :3].T, np.eye(3), atol=1e-4):
        raise ValueError(f"{path}: the 3 × 3 block is not a rotation")
    return m


def _csv_stream(path: str) -> PoseStream:
    from jaxrisk.readers.tables import read_rows

    try:
        table = read_rows(path, ("t", "x", "y", "z"))
    except ValueError as err:
        raise ValueError(f"{err} (expected columns t,x,y,z[,qx,qy,qz,qw])") from err
    rows = [row for _, row in table]
    if not rows:
        raise ValueError(f"{path}: no poses (expected columns t,x,y,z[,qx,qy,qz,qw])")
    try:
        t = np.array([float(r["t"]) for r in rows])
        p = np.array([[float(r[k]) for k in "xyz"] for r in rows])
        has_q = {"qx", "qy", "qz", "qw"} <= set(rows[0])
        q = np.array(
            [
                [float(r[k]) for k in ("qx", "qy", "qz", "qw")] if has_q else [0, 0, 0, 1]
                for r in rows
            ]
        )
    except ValueError as err:
        raise ValueError(f"{path}: not a number ({err})") from err
    stamps, first = np.unique(t, return_index=True)
    if len(stamps) < len(t):
        again = next(i for i in range(len(t)) if i not in set(first.tolist()))
        raise ValueError(
            f"{path}, row {table[again][0]}: time {float(t[again]):g} is listed again; give one "
            "pose per time stamp"
        )
    return PoseStream(t, p, q, path)


def bag_stream(bag: str, topic: str) -> PoseStream:
    """Poses of a ``PoseStamped`` / ``TransformStamped`` topic of a ROS 2 bag."""
    from pathlib import Path

    from jaxrisk.readers.rosbag import rosbags_reader

    reader_type, typestore = rosbags_reader()
    folder = Path(bag if os.path.isdir(bag) else os.path.dirname(bag))
    t, p, q = [], [], []
    with reader_type([folder], default_typestore=typestore) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            topics = sorted({c.topic for c in reader.connections})
            raise ValueError(f"no topic {topic!r} in {bag} (it has {topics})")
        for conn, ns, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            if hasattr(msg, "pose"):
                pos, ori = msg.pose.position, msg.pose.orientation
            elif hasattr(msg, "transform"):
                pos, ori = msg.transform.translation, msg.transform.rotation
            else:
                raise ValueError(f"{topic} is {conn.msgtype}: not PoseStamped/TransformStamped")
            stamp = msg.header.stamp
            t.append(stamp.sec + stamp.nanosec * 1e-9 if stamp.sec or stamp.nanosec else ns * 1e-9)
            p.append([pos.x, pos.y, pos.z])
            q.append([ori.x, ori.y, ori.z, ori.w])
    if not t:
        raise ValueError(f"{bag}: no messages on {topic}")
    return PoseStream(np.array(t), np.array(p), np.array(q), f"{bag} {topic}")


def read_stream(spec: str, bag: str | None = None) -> PoseStream:
    """A pose stream from a CSV, an authors' ``pose_data.npz``, or a topic of ``bag``."""
    if os.path.isfile(spec):
        if spec.endswith(".npz"):
            with NpzArrays(spec) as f:
                missing = {"timestamps", "positions", "orientations"} - set(f.files)
                if missing:
                    raise ValueError(f"{spec}: missing arrays {sorted(missing)}")
                t = f["timestamps"].astype(np.float64) * 1e-9
                return PoseStream(t, f["positions"], f["orientations"], spec)
        return _csv_stream(spec)
    if spec.startswith("/") and bag is not None and not os.path.exists(spec):
        return bag_stream(bag, spec)
    raise FileNotFoundError(f"no pose file {spec!r} (and not a topic of a ROS 2 bag input)")


def camera_poses(spec: str, bag: str | None = None) -> "PoseStream | np.ndarray":
    """A camera pose: a static 4 × 4 (``.npy`` / ``.json``) or a stream (:func:`read_stream`)."""
    if os.path.isfile(spec) and spec.endswith((".npy", ".json")):
        return read_static_pose(spec)
    return read_stream(spec, bag)


class WithHeldPoses(FrameSource):
    """``source`` with held positions from a world-frame pose stream and the camera pose.

    Frames are matched to poses by time stamp (nearest within ``tolerance`` seconds); a
    frame without a held (or camera) pose that close gets a NaN position: it is scored
    invalid, never as safe.
    """

    def __init__(
        self,
        source: FrameSource,
        held: PoseStream,
        camera,
        *,
        tolerance: float = 0.02,
        camera_frame: str = "optical",
    ):
        stamps = source.stamps
        if not np.all(np.isfinite(stamps)):
            raise ValueError(
                f"{source.path}: frames have no time stamps (give --fps or use a recording with "
                "stamps): pose streams are matched to frames by time"
            )
        idx, ok = held.at(stamps, tolerance)
        if isinstance(camera, PoseStream):
            cam_idx, cam_ok = camera.at(stamps, tolerance)
            transforms, ok = matrices(camera)[cam_idx], ok & cam_ok
        else:
            transforms = camera
        if not ok.any():
            raise ValueError(
                f"{source.path}: no held pose within {tolerance:g} s of any frame (frames "
                f"{stamps.min():.3f}…{stamps.max():.3f} s, poses {held.stamps.min():.3f}…"
                f"{held.stamps.max():.3f} s): do the clocks agree?"
            )
        pos = in_camera(held.positions[idx].astype(np.float64), transforms, camera_frame)
        pos[~ok] = np.nan
        self._source, self._positions = source, pos.astype(np.float32)
        fixed = "a static camera pose" if not isinstance(camera, PoseStream) else camera.source
        super().__init__(
            path=source.path,
            kind=source.kind,
            numbers=source.numbers,
            stamps=stamps,
            size=source.size,
            intrinsics=source.intrinsics,
            has_rgb=source.has_rgb,
            has_depth=source.has_depth,
            has_held=True,
            has_features=source.has_features,
            dropped=source.dropped,
            depth_stated=source.depth_stated,
            label=source.label,
            conventions={
                **source.conventions,
                "held": f"{held.source} (world) through "
                f"{fixed} ({camera_frame} camera frame), nearest within {tolerance:g} s; "
                f"{int((~ok).sum())} frames without a pose",
            },
        )

    def _frames(self, start: int):
        for i, frame in enumerate(self._source.frames(start), start):
            yield replace(frame, held_position=self._positions[i])

"""ROS 2 bags through the ``rosbags`` package (``pip install 'jaxrisk[ros]'``; no ROS install).

Streams: colour (``sensor_msgs/Image`` rgb8/bgr8/rgba8/bgra8/mono8 or ``CompressedImage``),
depth (``Image`` 32FC1 metres — NaN, inf, ≤ 0 invalid — or 16UC1 millimetres) and
``CameraInfo`` (``k`` row-major 3 × 3, checked against the image size). Topics are chosen
by name or found by type (depth: the image topic with ``depth`` in its name; colour: the
other one; info: the one in the colour topic's namespace). Time stamps are the messages'
``header.stamp`` (the sensor's time; the bag's receive time where a stamp is zero), in
seconds. Each colour frame is paired with the nearest depth frame within ``tolerance``
(default 0.02 s); colour frames without one are dropped and listed in ``dropped``.
"""

import os
import struct
from pathlib import Path

import cv2
import numpy as np

from jaxrisk.readers.arrays import nearest_pairs
from jaxrisk.readers.frames import Frame, FrameSource, common_depth
from jaxrisk.readers.intrinsics import check_size, from_matrix, read_intrinsics

IMAGE = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
INFO = "sensor_msgs/msg/CameraInfo"


def rosbags_reader():
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError as err:
        raise ImportError(
            "reading ROS 2 bags needs the rosbags package: pip install 'jaxrisk[ros]'"
        ) from err
    return AnyReader, get_typestore(Stores.ROS2_HUMBLE)


def is_bag(path: str) -> bool:
    """A rosbag2 directory (``metadata.yaml``) or a ``.db3`` / ``.mcap`` file in one."""
    folder = path if os.path.isdir(path) else os.path.dirname(path)
    return os.path.isfile(os.path.join(folder, "metadata.yaml")) and (
        os.path.isdir(path) or path.endswith((".db3", ".mcap"))
    )


def header_stamp(raw: bytes, fallback_ns: int) -> float:
    """``header.stamp`` of a CDR message whose first field is a Header, in seconds."""
    endian = "<" if raw[1] == 1 else ">"
    sec, nanosec = struct.unpack_from(f"{endian}iI", raw, 4)
    return sec + nanosec * 1e-9 if (sec or nanosec) else fallback_ns * 1e-9


def _pick(connections, topic: str | None, types, what: str, prefer=None):
    by_topic = {c.topic: c for c in connections}
    if topic is not None:
        if topic not in by_topic:
            raise ValueError(f"no topic {topic!r} for {what} (the bag has {sorted(by_topic)})")
        if by_topic[topic].msgtype not in types:
            raise ValueError(f"topic {topic!r} is {by_topic[topic].msgtype}, {what} needs {types}")
        return by_topic[topic]
    found = [c for c in connections if c.msgtype in types and (prefer is None or prefer(c))]
    if len(found) != 1:
        has = "none" if not found else ", ".join(c.topic for c in found)
        raise ValueError(f"cannot tell which topic is {what} (candidates: {has}): name it")
    return found[0]


def _decode(msg, depth: bool, where: str) -> np.ndarray:
    if hasattr(msg, "format"):  # CompressedImage
        if "compressedDepth" in msg.format:
            raise ValueError(f"{where}: compressedDepth images are not supported")
        image = cv2.imdecode(np.asarray(msg.data, np.uint8), cv2.IMREAD_UNCHANGED)
        if image is None:
            raise ValueError(f"{where}: cannot decode the compressed image ({msg.format})")
        if depth:
            return common_depth(image, None)
        return cv2.cvtColor(image, cv2.COLOR_GRAY2RGB if image.ndim == 2 else cv2.COLOR_BGR2RGB)
    kinds = {
        "32FC1": ("f4", 1),
        "16UC1": ("u2", 1),
        "mono16": ("u2", 1),
        "mono8": ("u1", 1),
        "rgb8": ("u1", 3),
        "bgr8": ("u1", 3),
        "rgba8": ("u1", 4),
        "bgra8": ("u1", 4),
    }
    if msg.encoding not in kinds:
        raise ValueError(f"{where}: image encoding {msg.encoding!r} is not supported")
    code, channels = kinds[msg.encoding]
    dtype = np.dtype(code).newbyteorder(">" if msg.is_bigendian else "<")
    rows = np.asarray(msg.data, np.uint8).reshape(msg.height, msg.step)
    pixels = rows[:, : msg.width * channels * dtype.itemsize].copy().view(dtype)
    image = pixels.reshape(msg.height, msg.width, channels).squeeze(-1 if channels == 1 else ())
    if depth:
        if msg.encoding not in ("32FC1", "16UC1", "mono16"):
            raise ValueError(f"{where}: depth must be 32FC1 or 16UC1, got {msg.encoding!r}")
        return common_depth(image.astype(dtype.newbyteorder("=")), None)
    convert = {"bgr8": cv2.COLOR_BGR2RGB, "rgba8": cv2.COLOR_RGBA2RGB, "bgra8": cv2.COLOR_BGRA2RGB}
    if msg.encoding == "mono8":
        return cv2.cvtColor(image, cv2.COLOR_GRAY2RGB)
    return cv2.cvtColor(image, convert[msg.encoding]) if msg.encoding in convert else image


class BagSource(FrameSource):
    """A ROS 2 bag's colour, depth and camera-info streams (module docstring)."""

    def __init__(
        self,
        path: str,
        *,
        rgb_topic: str | None = None,
        depth_topic: str | None = None,
        info_topic: str | None = None,
        intrinsics=None,
        tolerance: float = 0.02,
    ):
        reader_type, self._typestore = rosbags_reader()
        self._bag = Path(path if os.path.isdir(path) else os.path.dirname(path))
        with reader_type([self._bag], default_typestore=self._typestore) as reader:
            conns = reader.connections
            is_depth = lambda c: "depth" in c.topic.lower()  # noqa: E731
            depth_c = _pick(conns, depth_topic, IMAGE, "depth", is_depth)
            rgb_c = _pick(conns, rgb_topic, IMAGE, "colour", lambda c: not is_depth(c))
            stamps = {rgb_c.topic: [], depth_c.topic: []}
            for conn, t, raw in reader.messages(connections=[rgb_c, depth_c]):
                stamps[conn.topic].append(header_stamp(raw, t))
            k, size, k_source = None, None, "none"
            if intrinsics is None:
                space = rgb_c.topic.rsplit("/", 1)[0]
                same = lambda c: c.topic.rsplit("/", 1)[0] == space  # noqa: E731
                infos = [c for c in conns if c.msgtype == INFO]
                if info_topic or infos:
                    prefer = same if info_topic is None and len(infos) > 1 else None
                    info_c = _pick(conns, info_topic, (INFO,), "camera info", prefer)
                    for conn, _, raw in reader.messages(connections=[info_c]):
                        msg = reader.deserialize(raw, conn.msgtype)
                        k = from_matrix(msg.k, f"{path} {info_c.topic}")
                        size, k_source = (int(msg.height), int(msg.width)), info_c.topic
                        break
            self._topics = (rgb_c.topic, depth_c.topic)
        rgb_t, depth_t = (np.array(stamps[topic]) for topic in self._topics)
        if not len(rgb_t) or not len(depth_t):
            empty = self._topics[0] if not len(rgb_t) else self._topics[1]
            raise ValueError(f"{path}: no messages on {empty}")
        self._pair, ok = nearest_pairs(rgb_t, depth_t, tolerance)
        self._keep = np.nonzero(ok)[0]
        first = next(self._stream(self._keep[:1], self._pair))[1]
        if intrinsics is not None:
            k, size = read_intrinsics(intrinsics, "--intrinsics")
            k_source = f"given ({intrinsics})"
        if k is not None:
            check_size(k, size, first.shape[:2], f"{path} {k_source}")
        super().__init__(
            path=path,
            kind="ros2-bag",
            numbers=self._keep.astype(np.int64),
            stamps=rgb_t[self._keep],
            size=first.shape[:2],
            intrinsics=k,
            conventions={
                "topics": f"colour {self._topics[0]}, depth {self._topics[1]}",
                "depth": "32FC1 metres or 16UC1 × 0.001 m",
                "valid": "depth > 0 and finite (NaN from the sensor = invalid)",
                "intrinsics": k_source,
                "time": f"header.stamp seconds; depth paired within {tolerance:g} s",
            },
            dropped=[
                f"{self._topics[0]} message {i} (t = {rgb_t[i]:.3f} s): no depth within "
                f"{tolerance:g} s"
                for i in np.nonzero(~ok)[0]
            ],
        )

    def _stream(self, keep: np.ndarray, pair: np.ndarray):
        """Yield ``(rgb message index, rgb, depth)`` for ``keep``, reading the bag once."""
        reader_type, _ = rosbags_reader()
        want_rgb = {int(i) for i in keep}
        last_use = {int(pair[i]): n for n, i in enumerate(keep)}  # depth j: last frame using it
        rgb_store, depth_store = {}, {}
        counters = [0, 0]
        out = 0
        with reader_type([self._bag], default_typestore=self._typestore) as reader:
            conns = [c for c in reader.connections if c.topic in self._topics]
            for conn, _, raw in reader.messages(connections=conns):
                if out == len(keep):
                    break
                is_depth = conn.topic == self._topics[1]
                i = counters[is_depth]
                counters[is_depth] += 1
                if (i in last_use) if is_depth else (i in want_rgb):
                    msg = reader.deserialize(raw, conn.msgtype)
                    store = depth_store if is_depth else rgb_store
                    store[i] = _decode(msg, is_depth, f"{self._bag} {conn.topic} message {i}")
                while out < len(keep):
                    r, d = int(keep[out]), int(pair[keep[out]])
                    if r not in rgb_store or d not in depth_store:
                        break
                    yield r, rgb_store.pop(r), depth_store[d]
                    if last_use[d] == out:
                        del depth_store[d]
                    out += 1

    def _frames(self, start: int):
        keep = self._keep[start:]
        for n, (i, rgb, depth) in enumerate(self._stream(keep, self._pair), start):
            if rgb.shape[:2] != self.size or depth.shape != self.size:
                raise ValueError(
                    f"{self.path}: message {i}: rgb {rgb.shape[:2]}, depth {depth.shape}, "
                    f"expected {self.size} (depth registered to colour)"
                )
            yield Frame(int(i), float(self.stamps[n]), rgb, depth)

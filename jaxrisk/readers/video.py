"""Video files (``.mp4``, ``.mov``, ``.avi``, ``.mkv`` through OpenCV) and TUM RGB-D folders.

**Video**: frames decoded in order (a seek decodes from the start: exact on every codec);
time stamps ``frame / fps`` (the container's rate unless ``fps`` is given). Depth, where
there is any, comes from a folder of numbered frames (``.png`` uint16 millimetres or
``.npy`` float metres, ``depth_scale`` to override): depth file number ``n`` is video frame
``n − first number``, and the counts must agree.

**TUM RGB-D** (``rgb.txt``, ``depth.txt``: ``timestamp path`` lines, ``#`` comments): each
RGB image paired with the nearest depth image within ``tolerance`` (0.02 s, as TUM's
``associate.py``), unpaired ones dropped; depth PNG ÷ 5000 = metres; intrinsics default to
TUM's ROS defaults (fx = fy = 525, cx = 319.5, cy = 239.5) unless given.
"""

import os

import cv2
import numpy as np

from jaxrisk.readers.arrays import load_image, nearest_pairs
from jaxrisk.readers.frames import Frame, FrameSource, common_depth, depth_image, numbered_files
from jaxrisk.readers.intrinsics import check_size, read_intrinsics

VIDEO_EXTENSIONS = (".mp4", ".mov", ".avi", ".mkv", ".m4v", ".webm")
TUM_DEFAULT_INTRINSICS = (525.0, 525.0, 319.5, 239.5)


def _given_intrinsics(intrinsics, size):
    if intrinsics is None:
        return None, "none (give --intrinsics)"
    k, k_size = read_intrinsics(intrinsics, "--intrinsics")
    where = intrinsics if isinstance(intrinsics, str) else "given"
    return check_size(k, k_size, size, where), f"given ({where})"


class VideoSource(FrameSource):
    """A video file, optionally with a depth folder (module docstring)."""

    def __init__(
        self,
        path: str,
        *,
        depth: str | None = None,
        intrinsics=None,
        fps: float | None = None,
        depth_scale=None,
    ):
        cap = cv2.VideoCapture(path)
        if not cap.isOpened():
            raise ValueError(f"{path}: cannot open as a video (OpenCV could not decode it)")
        try:
            rate = fps or cap.get(cv2.CAP_PROP_FPS) or None
            size = (int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)), int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)))
            n = 0
            while cap.grab():  # count exactly: container frame counts can be estimates
                n += 1
        finally:
            cap.release()
        if n == 0:
            raise ValueError(f"{path}: the video has no frames")
        numbers = np.arange(n, dtype=np.int64)
        self._depth = None
        if depth is not None:
            depth_numbers, self._depth = numbered_files(depth)
            if len(depth_numbers) != n:
                raise ValueError(
                    f"{depth}: {len(depth_numbers)} depth frames for {n} video frames in {path}"
                )
            numbers = depth_numbers
        k, k_source = _given_intrinsics(intrinsics, size)
        self._scale = depth_scale
        super().__init__(
            path=path,
            kind="video",
            numbers=numbers,
            stamps=np.arange(n) / rate if rate else np.full(n, np.nan),
            size=size,
            intrinsics=k,
            has_depth=depth is not None,
            conventions={
                "depth": (
                    f"{depth}: .png × {depth_scale or 0.001:g} m or .npy metres; file n = "
                    "video frame n − first number"
                    if depth
                    else "none (give --depth DIR)"
                ),
                "valid": "depth > 0 and finite",
                "intrinsics": k_source,
                "time": f"frame / {rate:g} fps" if rate else "none (give --fps)",
            },
        )

    def _frames(self, start: int):
        cap = cv2.VideoCapture(self.path)
        try:
            for _ in range(start):
                cap.grab()
            for i in range(start, len(self)):
                ok, bgr = cap.read()
                if not ok:
                    raise ValueError(f"{self.path}: frame {i} could not be decoded")
                depth = None
                if self._depth is not None:
                    path = self._depth[i]
                    raw = depth_image(load_image(path, cv2.IMREAD_UNCHANGED), path)
                    if raw.shape[:2] != self.size:
                        raise ValueError(f"{path}: depth {raw.shape[:2]}, video frames {self.size}")
                    depth = common_depth(raw, self._scale)
                rgb = bgr[..., ::-1].copy()
                yield Frame(int(self.numbers[i]), float(self.stamps[i]), rgb, depth)
        finally:
            cap.release()


def _tum_list(path: str) -> tuple[np.ndarray, list[str]]:
    stamps, files = [], []
    with open(path) as f:
        for n, line in enumerate(f, 1):
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            parts = line.split()
            try:
                stamps.append(float(parts[0]))
                files.append(os.path.join(os.path.dirname(path), parts[1]))
            except (ValueError, IndexError) as err:
                raise ValueError(f"{path}:{n}: expected 'timestamp path', got {line!r}") from err
    if not stamps:
        raise ValueError(f"{path}: no entries")
    return np.array(stamps), files


class TUMSource(FrameSource):
    """A TUM RGB-D sequence folder (module docstring)."""

    def __init__(self, path: str, *, intrinsics=None, tolerance: float = 0.02, depth_scale=None):
        rgb_t, self._rgb = _tum_list(os.path.join(path, "rgb.txt"))
        depth_t, self._depth = _tum_list(os.path.join(path, "depth.txt"))
        self._pair, ok = nearest_pairs(rgb_t, depth_t, tolerance)
        self._keep = np.nonzero(ok)[0]
        if not len(self._keep):
            raise ValueError(f"{path}: no rgb image has a depth image within {tolerance:g} s")
        first = cv2.imread(self._rgb[self._keep[0]], cv2.IMREAD_COLOR)
        if first is None:
            raise ValueError(f"{self._rgb[self._keep[0]]}: cannot read image")
        size = first.shape[:2]
        if intrinsics is None:
            k, k_source = np.array(TUM_DEFAULT_INTRINSICS, np.float32), "TUM ROS default"
        else:
            k, k_source = _given_intrinsics(intrinsics, size)
        self._scale = 1 / 5000 if depth_scale is None else depth_scale
        super().__init__(
            path=path,
            kind="tum",
            numbers=self._keep.astype(np.int64),
            stamps=rgb_t[self._keep],
            size=size,
            intrinsics=k,
            conventions={
                "depth": f"depth PNG × {self._scale:g} m (TUM: 5000 per metre)",
                "valid": "depth > 0",
                "intrinsics": k_source,
                "time": f"rgb.txt stamps; depth paired within {tolerance:g} s",
            },
            dropped=[
                f"{self._rgb[i]}: no depth within {tolerance:g} s" for i in np.nonzero(~ok)[0]
            ],
        )

    def _frames(self, start: int):
        for n, i in enumerate(self._keep[start:], start):
            bgr = cv2.imread(self._rgb[i], cv2.IMREAD_COLOR)
            depth_file = self._depth[self._pair[i]]
            raw = depth_image(load_image(depth_file, cv2.IMREAD_UNCHANGED), depth_file)
            for file, image in ((self._rgb[i], bgr), (depth_file, raw)):
                if image is None or image.shape[:2] != self.size:
                    raise ValueError(f"{file}: unreadable or not {self.size}")
            rgb = bgr[..., ::-1].copy()
            yield Frame(int(i), float(self.stamps[n]), rgb, common_depth(raw, self._scale))

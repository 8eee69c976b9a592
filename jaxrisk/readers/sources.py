"""``open_recording``: one opener for every recording kind (the table in docs/recordings.md).

=================  =========================================================================
kind               recognised by
=================  =========================================================================
project            ``.npz`` or a folder with ``meta.json`` (:mod:`jaxrisk.readers.recording`)
authors-folder     a folder with ``rgb_png/`` (or that ``rgb_png/`` itself)
authors-arrays     a folder with ``color.npy`` and ``depth.npy``
authors-extract    a folder with ``rgb_data.npz`` and ``depth_data.npz``
tum                a folder with ``rgb.txt`` and ``depth.txt``
ros2-bag           a folder with ``metadata.yaml`` (or its ``.db3`` / ``.mcap``)
video              ``.mp4``, ``.mov``, ``.avi``, ``.mkv``, ``.m4v``, ``.webm``
=================  =========================================================================

A project recording in a folder is read frame by frame; an ``.npz`` is compressed, so it is
read whole (write long recordings as folders). Its held object (``held`` ids and instance
masks) gives the held
position per frame — the mean back-projected point of its mask, NaN where unseen — and its
pixels are removed from the scene (their depth is invalid).
"""

import os

import cv2
import numpy as np

from jaxrisk.core.geometry import back_project, valid_depth
from jaxrisk.readers.arrays import load_image
from jaxrisk.readers.frames import (
    Frame,
    FrameSource,
    common_depth,
    depth_image,
    numbered_files,
    same_numbers,
)
from jaxrisk.readers.recording import read_npz
from jaxrisk.readers.tables import read_json
from jaxrisk.readers.video import VIDEO_EXTENSIONS


def mask_centroid(depth: np.ndarray, mask: np.ndarray, intrinsics: np.ndarray) -> np.ndarray:
    """Mean back-projected point ``[3]`` of ``mask``'s valid pixels (NaN if none)."""
    ok = mask & valid_depth(depth)
    if not ok.any():
        return np.full(3, np.nan, np.float32)
    points = back_project(np.nan_to_num(depth).astype(np.float64), intrinsics)
    return points[ok].mean(axis=0).astype(np.float32)


def _held_frame(number, stamp, rgb, depth, mask, held, intrinsics, features=None) -> Frame:
    position = np.full(3, np.nan, np.float32)
    if held >= 0:
        inside = mask == held
        position = mask_centroid(depth, inside, intrinsics)
        depth = np.where(inside, np.nan, depth).astype(np.float32)
    grid = None if features is None else np.asarray(features, np.float32)
    return Frame(number, stamp, rgb, depth, position, grid)


class ProjectSource(FrameSource):
    """A recording in the project's format; a folder is read frame by frame."""

    def __init__(self, path: str, *, fps: float | None = None):
        self._rec = None
        if os.path.isdir(path):
            meta_path = os.path.join(path, "meta.json")
            meta = read_json(meta_path)
            missing = [k for k in ("intrinsics", "held") if k not in meta]
            if missing:
                raise ValueError(f"{meta_path}: missing {missing}")
            numbers, self._depth = numbered_files(os.path.join(path, "depth"))
            mask_numbers, self._masks = numbered_files(os.path.join(path, "masks"))
            same_numbers(f"{path}/depth", numbers, "masks", mask_numbers)
            self._rgb = None
            if os.path.isdir(os.path.join(path, "rgb")):
                rgb_numbers, self._rgb = numbered_files(os.path.join(path, "rgb"))
                same_numbers(f"{path}/depth", numbers, "rgb", rgb_numbers)
            self._held = np.asarray(meta["held"], np.int32)
            grid = os.path.join(path, "feature_grid.npy")
            self._grid = np.load(grid, mmap_mode="r") if os.path.isfile(grid) else None
            if self._grid is not None and (
                self._grid.ndim != 4 or len(self._grid) != len(self._held)
            ):
                raise ValueError(
                    f"{grid}: shape {self._grid.shape}, expected [t, h, w, c] with t = "
                    f"{len(self._held)} frames"
                )
            if len(self._held) != len(numbers):
                raise ValueError(
                    f"{path}: {len(numbers)} frames, meta.json 'held' has {len(self._held)}"
                )
            self._unit = meta.get("depth_unit")
            k = np.asarray(meta["intrinsics"], np.float32)
            size = load_image(self._depth[0], cv2.IMREAD_UNCHANGED).shape[:2]
            has_rgb = self._rgb is not None
        else:
            self._rec = rec = read_npz(path)
            numbers, k, size, has_rgb = (
                np.arange(rec.frames),
                rec.intrinsics,
                rec.depth.shape[1:],
                rec.rgb is not None,
            )
            self._grid = rec.feature_grid
        super().__init__(
            path=path,
            kind="project",
            numbers=np.asarray(numbers, np.int64),
            stamps=numbers / fps if fps else np.full(len(numbers), np.nan),
            size=tuple(size),
            intrinsics=k,
            has_rgb=has_rgb,
            has_held=True,
            has_features=self._grid is not None,
            conventions={
                "depth": "metres (float) or millimetres (uint16), 0 / NaN invalid",
                "held": "mean back-projected point of the held object's mask",
                "intrinsics": "meta.json" if self._rec is None else "intrinsics array",
                "time": f"frame / {fps:g} fps" if fps else "none (give --fps)",
            },
        )

    def _frames(self, start: int):
        k = self.intrinsics
        for i in range(start, len(self)):
            stamp = float(self.stamps[i])
            grid = None if self._grid is None else self._grid[i]
            if self._rec is not None:
                r = self._rec
                rgb = None if r.rgb is None else r.rgb[i]
                depth = common_depth(r.depth[i], 1.0)  # read_npz gives metres
                yield _held_frame(i, stamp, rgb, depth, r.masks[i], r.held[i], k, grid)
                continue
            raw = depth_image(load_image(self._depth[i], cv2.IMREAD_UNCHANGED), self._depth[i])
            scale = {"m": 1.0, "mm": 0.001}.get(self._unit) if self._unit else None
            depth = common_depth(raw, scale)
            mask = load_image(self._masks[i], cv2.IMREAD_UNCHANGED).astype(np.int32)
            rgb = None
            if self._rgb is not None:
                rgb = load_image(self._rgb[i], cv2.IMREAD_COLOR)[..., ::-1].copy()
            number = int(self.numbers[i])
            yield _held_frame(number, stamp, rgb, depth, mask, self._held[i], k, grid)


def recording_kind(path: str) -> str:
    """The reader for ``path`` (the table in the module docstring).

    Raises:
        FileNotFoundError: nothing at ``path``.
        ValueError: not a recording of any known kind (naming what was looked for).
    """
    from jaxrisk.readers.rosbag import is_bag

    if not os.path.exists(path):
        raise FileNotFoundError(f"no recording at {path!r}")
    has = lambda *names: all(os.path.exists(os.path.join(path, n)) for n in names)  # noqa: E731
    if os.path.isfile(path):
        ext = os.path.splitext(path)[1].lower()
        if ext in VIDEO_EXTENSIONS:
            return "video"
        if ext == ".npz":
            return "project"
        if is_bag(path):
            return "ros2-bag"
        raise ValueError(
            f"{path}: not a recording (expected .npz, a video {', '.join(VIDEO_EXTENSIONS)}, "
            "or a folder)"
        )
    if os.path.basename(os.path.normpath(path)) == "rgb_png" or has("rgb_png"):
        return "authors-folder"
    for kind, names in (
        ("project", ("meta.json",)),
        ("authors-arrays", ("color.npy", "depth.npy")),
        ("authors-extract", ("rgb_data.npz", "depth_data.npz")),
        ("tum", ("rgb.txt", "depth.txt")),
        ("ros2-bag", ("metadata.yaml",)),
    ):
        if has(*names):
            return kind
    raise ValueError(
        f"{path}: not a recording folder: expected meta.json (jaxrisk), rgb_png/ + depth_png_mm/ "
        "or color.npy + depth.npy or rgb_data.npz + depth_data.npz (the original authors'), "
        "rgb.txt + depth.txt (TUM) or metadata.yaml (ROS 2 bag)"
    )


def open_recording(
    path: str | os.PathLike,
    *,
    intrinsics=None,
    depth: str | None = None,
    fps: float | None = None,
    depth_scale: float | None = None,
    tolerance: float = 0.02,
    rgb_topic: str | None = None,
    depth_topic: str | None = None,
    info_topic: str | None = None,
) -> FrameSource:
    """Open any recording lazily (nothing but the index and the first frame is read).

    Args:
        path: a file or folder of a kind in the module docstring's table.
        intrinsics: a JSON file, ``"fx,fy,cx,cy"`` or numbers, overriding the recording's.
        depth: a folder of numbered depth frames for a video.
        fps: frame rate giving time stamps where the recording has none.
        depth_scale: metres per stored depth unit, overriding the kind's convention.
        tolerance: seconds within which colour and depth frames are paired by time stamp.
        rgb_topic, depth_topic, info_topic: ROS 2 bag topics (found by type if omitted).

    Returns:
        A :class:`jaxrisk.readers.frames.FrameSource`.
    """

    for name, value in (("fps", fps), ("depth_scale", depth_scale), ("tolerance", tolerance)):
        if value is not None and not (
            isinstance(value, int | float)
            and not isinstance(value, bool)
            and 0 < value < float("inf")
        ):
            raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    source = _open(
        os.fspath(path),
        intrinsics,
        depth,
        fps,
        depth_scale,
        tolerance,
        rgb_topic,
        depth_topic,
        info_topic,
    )
    source.depth_stated = depth_scale is not None
    return source


def _open(path, intrinsics, depth, fps, depth_scale, tolerance, rgb_topic, depth_topic, info_topic):
    from jaxrisk.readers import authors, rosbag, video

    kind = recording_kind(path)
    if depth is not None and kind != "video":
        raise ValueError(f"--depth DIR is for videos; {path} is a {kind} recording")
    if kind == "project":
        return ProjectSource(path, fps=fps)
    opts = dict(intrinsics=intrinsics, depth_scale=depth_scale)
    if kind == "authors-folder":
        return authors.AuthorsFolder(path, fps=fps, **opts)
    if kind == "authors-arrays":
        return authors.AuthorsArrays(path, fps=fps, **opts)
    if kind == "authors-extract":
        return authors.AuthorsExtract(path, tolerance=tolerance, **opts)
    if kind == "tum":
        return video.TUMSource(path, tolerance=tolerance, **opts)
    if kind == "video":
        return video.VideoSource(path, depth=depth, fps=fps, **opts)
    return rosbag.BagSource(
        path,
        rgb_topic=rgb_topic,
        depth_topic=depth_topic,
        info_topic=info_topic,
        intrinsics=intrinsics,
        tolerance=tolerance,
    )


class WithHeldMasks(FrameSource):
    """``source`` with the held object located by a folder of per-frame masks.

    Mask files are numbered like the recording's frames (any non-zero pixel is the held
    object); the held position is the mask's mean back-projected point (NaN where the mask
    is empty or has no depth) and its pixels are removed from the scene.
    """

    def __init__(self, source: FrameSource, folder: str):
        numbers, files = numbered_files(folder)
        same_numbers(f"{source.path} frames", source.numbers, folder, numbers)
        if source.intrinsics is None:
            raise ValueError(f"{source.path}: held masks need intrinsics (give --intrinsics)")
        self._source, self._files = source, dict(zip(numbers.tolist(), files, strict=True))
        super().__init__(
            path=source.path,
            kind=source.kind,
            numbers=source.numbers,
            stamps=source.stamps,
            size=source.size,
            intrinsics=source.intrinsics,
            has_rgb=source.has_rgb,
            has_depth=source.has_depth,
            has_held=True,
            has_features=source.has_features,
            dropped=source.dropped,
            depth_stated=source.depth_stated,
            label=source.label,
            conventions={**source.conventions, "held": f"mean point of the masks in {folder}"},
        )

    def _frames(self, start: int):
        for frame in self._source.frames(start):
            path = self._files[frame.number]
            mask = cv2.imread(path, cv2.IMREAD_UNCHANGED)
            if mask is None or mask.shape[:2] != self.size:
                got = "unreadable" if mask is None else f"{mask.shape[:2]}"
                raise ValueError(f"{path}: held mask {got}, frames {self.size}")
            inside = (mask.reshape(*mask.shape[:2], -1) > 0).any(-1)
            position = mask_centroid(frame.depth, inside, self.intrinsics)
            depth = np.where(inside, np.nan, frame.depth).astype(np.float32)
            yield Frame(frame.number, frame.stamp, frame.rgb, depth, position, frame.features)

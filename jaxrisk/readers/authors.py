"""The original authors' recordings: their scene folders and their array extracts.

- **Scene folder** ``<scene>/rgb_png/NNNNNN.png``, ``depth_png_mm/NNNNNN.png`` (uint16
  millimetres, 0 = no depth), optional ``depth_valid_mask/NNNNNN.png`` (> 127 = valid),
  intrinsics in a JSON beside them (``K`` 3 × 3, ``width``, ``height``) or given.
- **Array extract** ``color.npy [N, H, W, 3]`` uint8 RGB and ``depth.npy [N, H, W]``
  (float metres; integer = millimetres), read a frame at a time.
- **Bag extract** (their ``read_bag.py``): ``rgb_data.npz`` (``timestamps`` ns, ``data``
  ``[N, H, W, 3]`` BGR as ``cv2.imdecode`` gives), ``depth_data.npz`` (``timestamps``,
  ``data`` float32 metres with NaN already 0, or uint16 mm), ``camera_info.json``; RGB and
  depth paired by nearest time stamp within a tolerance, unpaired RGB frames dropped.
"""

import glob
import os

import cv2
import numpy as np

from jaxrisk.readers.arrays import ArrayFrames, load_image, nearest_pairs, npy_frames, npz_member
from jaxrisk.readers.frames import (
    Frame,
    FrameSource,
    common_depth,
    depth_image,
    numbered_files,
    same_numbers,
)
from jaxrisk.readers.intrinsics import check_size, read_intrinsics


def find_intrinsics(folder: str, given, size: tuple[int, int]) -> tuple[np.ndarray, str]:
    """Intrinsics given, else the one JSON with intrinsics in ``folder``: ``(k, source)``."""
    if given is not None:
        k, k_size = read_intrinsics(given, "--intrinsics")
        where = given if isinstance(given, str) else "given"
        return check_size(k, k_size, size, where), f"given ({where})"
    found = {}
    for path in sorted(glob.glob(os.path.join(folder, "*.json"))):
        try:
            found[path] = read_intrinsics(path)
        except (ValueError, OSError):
            continue
    if not found:
        raise ValueError(
            f"{folder}: no intrinsics (no JSON with K or fx, fy, cx, cy beside the frames): "
            "give --intrinsics FILE or fx,fy,cx,cy"
        )
    distinct = {tuple(k.tolist()) for k, _ in found.values()}
    if len(distinct) > 1:
        raise ValueError(
            f"{folder}: several intrinsics files disagree ({', '.join(found)}): "
            "choose one with --intrinsics"
        )
    path, (k, k_size) = next(iter(found.items()))
    return check_size(k, k_size, size, path), path


def _image(path: str, flags: int) -> np.ndarray:
    return load_image(path, flags)


def _rgb(path: str) -> np.ndarray:
    image = _image(path, cv2.IMREAD_COLOR)
    return image if path.endswith(".npy") else image[..., ::-1].copy()


class AuthorsFolder(FrameSource):
    """``<scene>/rgb_png``, ``depth_png_mm``, ``depth_valid_mask`` (module docstring)."""

    def __init__(self, path: str, *, intrinsics=None, fps: float | None = None, depth_scale=None):
        scene = os.path.dirname(path) if os.path.basename(path) == "rgb_png" else path
        numbers, self._rgb = numbered_files(os.path.join(scene, "rgb_png"))
        depth_dir = os.path.join(scene, "depth_png_mm")
        if not os.path.isdir(depth_dir):
            raise ValueError(f"{scene}: rgb_png/ without depth_png_mm/ beside it")
        depth_numbers, self._depth = numbered_files(depth_dir)
        same_numbers(f"{scene}/rgb_png", numbers, "depth_png_mm", depth_numbers)
        mask_dir = os.path.join(scene, "depth_valid_mask")
        self._mask = None
        if os.path.isdir(mask_dir):
            mask_numbers, self._mask = numbered_files(mask_dir)
            same_numbers(f"{scene}/rgb_png", numbers, "depth_valid_mask", mask_numbers)
        first = _rgb(self._rgb[0])
        k, k_source = find_intrinsics(scene, intrinsics, first.shape[:2])
        self._scale = 0.001 if depth_scale is None else float(depth_scale)
        super().__init__(
            path=scene,
            kind="authors-folder",
            numbers=numbers,
            stamps=numbers / fps if fps else np.full(len(numbers), np.nan),
            size=first.shape[:2],
            intrinsics=k,
            conventions={
                "depth": f"depth_png_mm/*.png × {self._scale:g} m (0 = invalid)",
                "valid": "depth_valid_mask > 127" if self._mask else "depth > 0",
                "intrinsics": k_source,
                "time": f"frame number / {fps:g} fps" if fps else "none (give --fps)",
            },
        )

    def _frames(self, start: int):
        for i in range(start, len(self)):
            rgb = _rgb(self._rgb[i])
            raw = depth_image(_image(self._depth[i], cv2.IMREAD_UNCHANGED), self._depth[i])
            valid = None
            if self._mask is not None:
                mask = _image(self._mask[i], cv2.IMREAD_UNCHANGED)
                valid = (mask[..., 0] if mask.ndim == 3 else mask) > 127
            for name, image in (("depth", raw), ("depth_valid_mask", valid)):
                if image is not None and image.shape[:2] != self.size:
                    raise ValueError(
                        f"{self._depth[i] if name == 'depth' else self._mask[i]}: {name} is "
                        f"{image.shape[:2]}, rgb is {self.size}"
                    )
            if rgb.shape[:2] != self.size:
                raise ValueError(f"{self._rgb[i]}: rgb is {rgb.shape[:2]}, frame 0 {self.size}")
            depth = common_depth(raw, self._scale, valid)
            yield Frame(int(self.numbers[i]), float(self.stamps[i]), rgb, depth)


class AuthorsArrays(FrameSource):
    """``color.npy`` + ``depth.npy`` in one folder, read a frame at a time."""

    def __init__(self, path: str, *, intrinsics=None, fps: float | None = None, depth_scale=None):
        self._color = npy_frames(os.path.join(path, "color.npy"))
        self._depth = npy_frames(os.path.join(path, "depth.npy"))
        n = len(self._color)
        if self._color.ndim != 4 or self._color.shape[-1] != 3 or self._color.dtype != np.uint8:
            raise ValueError(
                f"{path}/color.npy: expected [N, H, W, 3] uint8, got {self._color.shape} "
                f"{self._color.dtype}"
            )
        if self._depth.shape != self._color.shape[:3]:
            raise ValueError(
                f"{path}: depth.npy is {self._depth.shape}, color.npy {self._color.shape[:3]}"
            )
        size = self._color.shape[1:3]
        k, k_source = find_intrinsics(path, intrinsics, size)
        integer = np.issubdtype(self._depth.dtype, np.integer)
        self._scale = depth_scale if depth_scale is not None else (0.001 if integer else 1.0)
        numbers = np.arange(n)
        super().__init__(
            path=path,
            kind="authors-arrays",
            numbers=numbers,
            stamps=numbers / fps if fps else np.full(n, np.nan),
            size=size,
            intrinsics=k,
            conventions={
                "depth": f"depth.npy ({self._depth.dtype}) × {self._scale:g} m",
                "valid": "depth > 0 and finite",
                "intrinsics": k_source,
                "time": f"index / {fps:g} fps" if fps else "none (give --fps)",
            },
        )

    def _frames(self, start: int):
        for i in range(start, len(self)):
            depth = common_depth(np.asarray(self._depth[i]), self._scale)
            yield Frame(i, float(self.stamps[i]), np.array(self._color[i]), depth)


def _stamps(x) -> np.ndarray:
    """Time stamps in ns (a lazy or loaded array) → seconds."""
    if isinstance(x, ArrayFrames):
        x = np.stack([x[i] for i in range(len(x))]) if len(x) else np.zeros(0)
    return np.asarray(x, np.float64).reshape(-1) * 1e-9


class AuthorsExtract(FrameSource):
    """``rgb_data.npz`` + ``depth_data.npz`` + ``camera_info.json`` (module docstring)."""

    def __init__(self, path: str, *, intrinsics=None, tolerance: float = 0.02, depth_scale=None):
        rgb_file, depth_file = (os.path.join(path, f"{s}_data.npz") for s in ("rgb", "depth"))
        self._rgb = npz_member(rgb_file, "data")
        self._depth = npz_member(depth_file, "data")
        rgb_t, depth_t = (_stamps(npz_member(f, "timestamps")) for f in (rgb_file, depth_file))
        streams = ((rgb_file, self._rgb, rgb_t, 4), (depth_file, self._depth, depth_t, 3))
        for file, data, t, dims in streams:
            if data.ndim != dims or len(t) != len(data):
                raise ValueError(
                    f"{file}: data {data.shape} with {len(t)} timestamps (expected "
                    f"{'[N, H, W, 3]' if dims == 4 else '[N, H, W]'} and N timestamps)"
                )
        if len(depth_t) == 0:
            raise ValueError(f"{depth_file}: no depth frames")
        size = self._rgb.shape[1:3]
        if self._depth.shape[1:3] != size:
            raise ValueError(f"{path}: depth frames are {self._depth.shape[1:3]}, rgb {size}")
        self._pair, ok = nearest_pairs(rgb_t, depth_t, tolerance)
        self._keep = np.nonzero(ok)[0]
        k, k_source = find_intrinsics(path, intrinsics, size)
        integer = np.issubdtype(self._depth.dtype, np.integer)
        self._scale = depth_scale if depth_scale is not None else (0.001 if integer else 1.0)
        super().__init__(
            path=path,
            kind="authors-extract",
            numbers=self._keep.astype(np.int64),
            stamps=rgb_t[self._keep],
            size=size,
            intrinsics=k,
            conventions={
                "depth": f"depth_data.npz data ({self._depth.dtype}) × {self._scale:g} m",
                "valid": "depth > 0 and finite (their extract stores NaN as 0)",
                "intrinsics": k_source,
                "time": f"rgb timestamps (ns → s); depth paired within {tolerance:g} s",
                "colour": "rgb_data.npz is BGR (cv2.imdecode): converted to RGB",
            },
            dropped=[
                f"rgb message {i} (t = {rgb_t[i]:.3f} s): no depth within {tolerance:g} s"
                for i in np.nonzero(~ok)[0]
            ],
        )

    def _frames(self, start: int):
        for n, i in enumerate(self._keep[start:], start):
            rgb = np.asarray(self._rgb[i])[..., ::-1].copy()
            depth = common_depth(np.asarray(self._depth[self._pair[i]]), self._scale)
            yield Frame(int(i), float(self.stamps[n]), rgb, depth)

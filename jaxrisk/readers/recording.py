"""Recordings of demonstrations: RGB-D frames, instance masks, held ids and features.

One format, two containers, one reader (``read_recording``) for real and synthetic data;
:mod:`jaxrisk.writers.recording` writes them.

**Single ``.npz``** with arrays:

| key | shape / dtype | meaning |
|---|---|---|
| ``depth`` | ``[t, H, W]`` float (metres) or uint16 (millimetres) | 0 / NaN = invalid |
| ``depth_unit`` | ``"m"`` or ``"mm"`` (optional; default ``m`` for float, ``mm`` for ints) | |
| ``masks`` | ``[t, H, W]`` int | instance id per pixel (ids of ``object_ids``; others = none) |
| ``intrinsics`` | ``[4]`` float | fx, fy, cx, cy in pixels of ``H × W`` |
| ``object_ids``, ``categories`` | ``[K]`` int, ``[K]`` str | id → category name |
| ``held`` | ``[t]`` int | id of the held object per frame, −1 for none |
| ``rgb`` | ``[t, H, W, 3]`` uint8 (optional) | |
| ``object_features`` | ``[t, K, c]`` float (optional) | per-frame object features (NaN: unseen) |
| ``feature_grid`` | ``[t, h, w, c]`` float (optional) | dense features |

**Directory**: ``meta.json`` (``intrinsics``, ``depth_unit``, ``objects``: list of
``{"id", "category"}``, ``held``: list) with ``rgb/NNNNNN.png``, ``depth/NNNNNN.png``
(uint16 millimetres) or ``depth/NNNNNN.npy`` (float metres), ``masks/NNNNNN.png`` (uint16
ids), and optionally ``object_features.npy`` / ``feature_grid.npy``.
"""

import os
from dataclasses import dataclass

import numpy as np

from jaxrisk.readers.arrays import NpzArrays, load_image, load_npy
from jaxrisk.readers.frames import depth_image, numbered_files, same_numbers
from jaxrisk.readers.tables import read_json


@dataclass
class Recording:
    """One recording; depth always in metres here."""

    depth: np.ndarray  # [t, H, W] float32 metres
    masks: np.ndarray  # [t, H, W] int32
    intrinsics: np.ndarray  # [4]
    object_ids: np.ndarray  # [K]
    categories: tuple[str, ...]  # [K]
    held: np.ndarray  # [t], −1 none
    rgb: np.ndarray | None = None
    object_features: np.ndarray | None = None  # [t, K, c]
    feature_grid: np.ndarray | None = None  # [t, h, w, c]
    source: str = "<memory>"

    def __post_init__(self):
        self.validate()

    @property
    def frames(self) -> int:
        return int(self.depth.shape[0])

    def category_of(self, object_id: int) -> str:
        return self.categories[int(np.nonzero(self.object_ids == object_id)[0][0])]

    def validate(self) -> None:
        """Raise a ValueError naming the file and the offending array/frame."""
        where = self.source
        if self.depth.ndim != 3:
            raise ValueError(f"{where}: depth must be [t, H, W], got shape {self.depth.shape}")
        t, h, w = self.depth.shape
        if self.masks.shape != (t, h, w):
            raise ValueError(
                f"{where}: masks shape {self.masks.shape} does not match depth {self.depth.shape}"
            )
        if self.held.shape != (t,):
            raise ValueError(
                f"{where}: held has {self.held.shape[0] if self.held.ndim else 0} frames, depth {t}"
            )
        if len(self.categories) != len(self.object_ids):
            raise ValueError(
                f"{where}: {len(self.object_ids)} object ids but {len(self.categories)} categories"
            )
        k = np.asarray(self.intrinsics)
        if k.shape != (4,) or not np.all(np.isfinite(k)) or not (k[0] > 0 and k[1] > 0):
            raise ValueError(
                f"{where}: intrinsics must be 4 finite numbers fx, fy, cx, cy with fx, fy > 0, "
                f"got {self.intrinsics}"
            )
        bad = [i for i, x in enumerate(self.held) if x >= 0 and x not in self.object_ids]
        if bad:
            raise ValueError(f"{where}: frame {bad[0]} holds unknown object id {self.held[bad[0]]}")
        for name in ("rgb", "object_features", "feature_grid"):
            x = getattr(self, name)
            if x is not None and x.shape[0] != t:
                raise ValueError(f"{where}: {name} has {x.shape[0]} frames, depth has {t}")
        if self.rgb is not None and self.rgb.shape[1:3] != (h, w):
            raise ValueError(f"{where}: rgb is {self.rgb.shape[1:3]}, depth {(h, w)}")
        if self.object_features is not None and self.object_features.shape[1] != len(
            self.object_ids
        ):
            raise ValueError(
                f"{where}: object_features has {self.object_features.shape[1]} objects, "
                f"object_ids {len(self.object_ids)}"
            )


def _depth_metres(depth: np.ndarray, unit: str | None, where: str) -> np.ndarray:
    if depth.dtype.itemsize < 2 or depth.dtype == np.bool_ or depth.dtype.kind == "c":
        raise ValueError(
            f"{where}: depth is {depth.dtype}; expected 16-bit millimetres or float metres "
            "(an 8-bit picture of depth cannot be scored)"
        )
    stated = unit is not None
    unit = unit or ("mm" if np.issubdtype(depth.dtype, np.integer) else "m")
    if unit not in ("m", "mm"):
        raise ValueError(f"{where}: depth_unit must be 'm' or 'mm', got {unit!r}")
    depth = depth.astype(np.float32)
    depth = depth / 1000.0 if unit == "mm" else depth
    if not stated:  # a unit taken from the dtype: a float recording of millimetres is refused
        from jaxrisk.readers.frames import plausible_depth

        advice = "state the recording's depth_unit: 'mm', or 'm' for a scene that far"
        for i in range(0, len(depth), max(1, len(depth) // 8)):
            plausible_depth(depth[i], f"{where}, frame {i}", advice)
    return depth


def read_npz(path: str | os.PathLike) -> Recording:
    path = os.fspath(path)
    with NpzArrays(path) as f:
        need = ("depth", "masks", "intrinsics", "object_ids", "categories", "held")
        missing = [k for k in need if k not in f.files]
        if missing:
            raise ValueError(f"{path}: missing arrays {missing}")
        get = lambda k: f[k] if k in f.files else None  # noqa: E731
        unit = str(f["depth_unit"]) if "depth_unit" in f.files else None
        return Recording(
            depth=_depth_metres(f["depth"], unit, path),
            masks=f["masks"].astype(np.int32),
            intrinsics=f["intrinsics"].astype(np.float32),
            object_ids=f["object_ids"].astype(np.int32),
            categories=tuple(str(c) for c in f["categories"]),
            held=f["held"].astype(np.int32),
            rgb=get("rgb"),
            object_features=get("object_features"),
            feature_grid=get("feature_grid"),
            source=path,
        )


def read_directory(path: str | os.PathLike) -> Recording:
    import cv2

    path = os.fspath(path)
    meta_path = os.path.join(path, "meta.json")
    if not os.path.isfile(meta_path):
        raise ValueError(f"{path}: not a recording directory (no meta.json)")
    meta = read_json(meta_path)
    if not isinstance(meta, dict):
        raise ValueError(f"{meta_path}: expected a JSON object")
    missing = [k for k in ("intrinsics", "held", "objects") if k not in meta]
    if missing:
        raise ValueError(f"{meta_path}: missing keys {missing}")
    held = np.asarray(meta["held"], np.int32)
    numbers, depth_files = numbered_files(os.path.join(path, "depth"))
    if len(numbers) != len(held):
        raise ValueError(f"{path}/depth: {len(numbers)} frames, meta.json 'held' has {len(held)}")

    def frames(folder, flags, check=lambda raw, file: raw):
        found, files = numbered_files(os.path.join(path, folder))
        same_numbers(f"{path}/depth", numbers, f"{path}/{folder}", found)
        out = [check(load_image(f, flags), f) for f in files]
        shapes = {x.shape[:2] for x in out}
        if len(shapes) > 1:
            raise ValueError(f"{path}/{folder}: frames of different sizes {sorted(shapes)}")
        return np.stack(out)

    depth = frames("depth", cv2.IMREAD_UNCHANGED, depth_image)
    masks = frames("masks", cv2.IMREAD_UNCHANGED).astype(np.int32)
    rgb = None
    if os.path.isdir(os.path.join(path, "rgb")):
        rgb = frames("rgb", cv2.IMREAD_COLOR)[..., ::-1].copy()
    load = lambda n: (
        load_npy(os.path.join(path, n)) if os.path.isfile(os.path.join(path, n)) else None
    )  # noqa: E731
    objects = meta["objects"]
    return Recording(
        depth=_depth_metres(depth, meta.get("depth_unit"), path),
        masks=masks,
        intrinsics=np.asarray(meta["intrinsics"], np.float32),
        object_ids=np.array([o["id"] for o in objects], np.int32),
        categories=tuple(o["category"] for o in objects),
        held=held,
        rgb=rgb,
        object_features=load("object_features.npy"),
        feature_grid=load("feature_grid.npy"),
        source=path,
    )


def read_recording(path: str | os.PathLike) -> Recording:
    """Read a ``.npz`` recording or a recording directory (see module docstring)."""
    path = os.fspath(path)
    if os.path.isdir(path):
        return read_directory(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no recording at {path!r}")
    return read_npz(path)

"""Camera intrinsics from the forms recordings carry them in → ``[fx, fy, cx, cy]``.

Accepted: four numbers (``"fx,fy,cx,cy"`` or a sequence); a 3 × 3 matrix ``K`` (nested or
row-major flat, as in ROS ``CameraInfo.k``); a JSON file with ``K``/``k`` (the original
authors' ``intrinsics.json``: ``K``, ``width``, ``height``), ``fx``/``fy``/``cx``/``cy``,
``intrinsics: [4]``, or the authors' ``camera_info.json`` extract (``data: [{K, width,
height}, ...]``, the first entry). ``width``/``height`` where given are checked against
the frames: intrinsics of another image size are an error, never silently used.
"""

import os

import numpy as np

from jaxrisk.readers.tables import read_json


def from_matrix(k, where: str) -> np.ndarray:
    """``K`` (3 × 3 or 9 row-major numbers) → ``[fx, fy, cx, cy]``."""
    k = np.asarray(k, np.float64)
    if k.size != 9:
        raise ValueError(f"{where}: K must be 3 × 3 (or 9 numbers), got shape {k.shape}")
    k = k.reshape(3, 3)
    return np.array([k[0, 0], k[1, 1], k[0, 2], k[1, 2]], np.float32)


def _from_document(doc, where: str) -> tuple[np.ndarray, tuple[int, int] | None]:
    if isinstance(doc, dict) and isinstance(doc.get("data"), list) and doc["data"]:
        doc = doc["data"][0]  # the authors' camera_info.json: one entry per message
    if isinstance(doc, list):
        return parse(doc, where), None
    if not isinstance(doc, dict):
        raise ValueError(f"{where}: expected a JSON object with K or fx, fy, cx, cy")
    size = None
    w, h = doc.get("width", doc.get("W")), doc.get("height", doc.get("H"))
    if w is not None and h is not None:
        size = (int(h), int(w))
    for key in ("K", "k", "camera_matrix"):
        if key in doc:
            value = doc[key]
            if isinstance(value, dict) and "data" in value:  # OpenCV/ROS yaml-as-json
                value = value["data"]
            return from_matrix(value, f"{where} {key!r}"), size
    if all(key in doc for key in ("fx", "fy", "cx", "cy")):
        return parse([doc[key] for key in ("fx", "fy", "cx", "cy")], where), size
    if "intrinsics" in doc:
        return parse(doc["intrinsics"], where), size
    raise ValueError(f"{where}: no intrinsics in it (expected K, k, fx/fy/cx/cy or intrinsics)")


def parse(value, where: str = "intrinsics") -> np.ndarray:
    """Four numbers or a 3 × 3 matrix → ``[fx, fy, cx, cy]`` float32 (finite, fx, fy > 0)."""
    if isinstance(value, str):
        try:
            value = [float(x) for x in value.replace(",", " ").split()]
        except ValueError as err:
            raise ValueError(f"{where}: expected fx,fy,cx,cy numbers, got {value!r}") from err
    k = np.asarray(value, np.float64)
    if k.size == 9:
        return from_matrix(k, where)
    if k.shape != (4,):
        raise ValueError(f"{where}: expected [fx, fy, cx, cy] or a 3 × 3 K, got shape {k.shape}")
    if not np.all(np.isfinite(k)) or k[0] <= 0 or k[1] <= 0:
        raise ValueError(f"{where}: fx, fy must be positive and all finite, got {k.tolist()}")
    return k.astype(np.float32)


def read_intrinsics(source, where: str = "intrinsics"):
    """``source`` (a JSON path, ``"fx,fy,cx,cy"`` or numbers) → ``(k [4], (H, W) or None)``."""
    if isinstance(source, str | os.PathLike) and os.path.isfile(source):
        path = os.fspath(source)
        doc = read_json(path)
        k, size = _from_document(doc, path)
        return parse(k, path), size
    if isinstance(source, str) and (source.endswith(".json") or os.sep in source):
        raise FileNotFoundError(f"no intrinsics file {source!r}")
    return parse(source, where), None


def check_size(k: np.ndarray, size, frames: tuple[int, int], where: str) -> np.ndarray:
    """Raise unless intrinsics for ``size`` (H, W) fit frames of ``frames`` (H, W)."""
    if size is not None and tuple(size) != tuple(frames):
        raise ValueError(
            f"{where}: intrinsics are for {size[1]}×{size[0]} images but the frames are "
            f"{frames[1]}×{frames[0]}: give intrinsics for the frames' size"
        )
    return k

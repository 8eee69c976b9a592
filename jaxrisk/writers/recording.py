"""Recordings of demonstrations written in the format :mod:`jaxrisk.readers.recording`
reads: a single ``.npz``, or a directory of PNG/NPY files."""

import io
import os

import numpy as np

from jaxrisk.readers.recording import Recording
from jaxrisk.writers.atomic import atomic_directory, write_atomic, write_json


def write_npz(path: str | os.PathLike, rec: Recording) -> None:
    """Write ``rec`` as a single ``.npz`` (atomically)."""
    arrays = dict(
        depth=rec.depth,
        depth_unit=np.array("m"),
        masks=rec.masks,
        intrinsics=rec.intrinsics,
        object_ids=rec.object_ids,
        categories=np.array(rec.categories),
        held=rec.held,
    )
    for k in ("rgb", "object_features", "feature_grid"):
        if getattr(rec, k) is not None:
            arrays[k] = getattr(rec, k)
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    write_atomic(path, buf.getvalue())


def write_directory(path: str | os.PathLike, rec: Recording) -> None:
    """Write ``rec`` as a directory of PNG/NPY files (depth as uint16 millimetres).

    The directory is built under a temporary name and renamed into place when complete.
    """
    import cv2

    def png(name: str, image: np.ndarray) -> bytes:
        ok, data = cv2.imencode(".png", image)
        if not ok:
            raise ValueError(f"cannot encode {name} of shape {image.shape} as PNG")
        return data.tobytes()

    def npy(array: np.ndarray) -> bytes:
        buf = io.BytesIO()
        np.save(buf, array)
        return buf.getvalue()

    with atomic_directory(path, marker="meta.json", what="recording") as tmp:
        for i in range(rec.frames):
            mm = np.clip(np.nan_to_num(rec.depth[i]) * 1000.0, 0, 65535).round()
            write_atomic(
                os.path.join(tmp, "depth", f"{i:06d}.png"), png("depth", mm.astype(np.uint16))
            )
            masks = rec.masks[i].astype(np.uint16)
            write_atomic(os.path.join(tmp, "masks", f"{i:06d}.png"), png("masks", masks))
            if rec.rgb is not None:
                write_atomic(
                    os.path.join(tmp, "rgb", f"{i:06d}.png"), png("rgb", rec.rgb[i][..., ::-1])
                )
        for k in ("object_features", "feature_grid"):
            if getattr(rec, k) is not None:
                write_atomic(os.path.join(tmp, f"{k}.npy"), npy(getattr(rec, k)))
        meta = dict(
            intrinsics=[float(x) for x in rec.intrinsics],
            depth_unit="mm",
            objects=[
                dict(id=int(i), category=c)
                for i, c in zip(rec.object_ids, rec.categories, strict=True)
            ],
            held=[int(x) for x in rec.held],
        )
        write_json(os.path.join(tmp, "meta.json"), meta)

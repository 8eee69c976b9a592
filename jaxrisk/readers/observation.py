"""Reading inputs of the command line: a static scene's observation for a risk map, held
trajectories, reference images and masks (and the automatic mask of a held object)."""

import os

import cv2
import numpy as np

from jaxrisk.readers.arrays import NpzArrays, load_npy
from jaxrisk.readers.recording import read_recording


def read_image(path: str) -> np.ndarray:
    """An RGB image file as ``[H, W, 3]`` uint8."""
    img = cv2.imread(path, cv2.IMREAD_COLOR)
    if img is None:
        raise FileNotFoundError(f"cannot read image {path!r}")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def read_mask(path: str) -> np.ndarray:
    """A mask image (any non-zero pixel is inside) as ``[H, W]`` bool."""
    img = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if img is None:
        raise FileNotFoundError(f"cannot read mask {path!r}")
    return (img.reshape(*img.shape[:2], -1) > 0).any(-1)


UNIT_ADVICE = "store depth as float metres, or as uint16 millimetres"


def metres(depth: np.ndarray, where: str) -> np.ndarray:
    """Depth ``[..., H, W]`` of an array file as float32 metres: uint16 is millimetres (as
    in recordings); float is metres, refused where its median is implausible (millimetres
    stored as float: a 700 m scene where every risk is "safe")."""
    from jaxrisk.readers.frames import plausible_depth

    depth = np.asarray(depth)
    if depth.dtype == np.uint16:
        return depth.astype(np.float32) * np.float32(0.001)
    if not np.issubdtype(depth.dtype, np.floating):
        raise ValueError(f"{where}: depth is {depth.dtype}; {UNIT_ADVICE}")
    frames = depth.reshape(-1, *depth.shape[-2:]) if depth.ndim >= 2 else depth[None, None]
    for i, image in enumerate(frames):
        plausible_depth(image, f"{where}, depth frame {i}", UNIT_ADVICE)
    return depth.astype(np.float32)


def read_observation(path: str, frame: int | None = None) -> dict:
    """One observation of a static scene for a risk map, from an ``.npz`` or a recording.

    An ``.npz`` with ``features`` (``[t, h, w, c]`` or ``[h, w, c]``), ``depth`` (float
    metres or uint16 millimetres; float with a median beyond 20 m is refused as a unit
    mix-up),
    ``intrinsics`` and optionally ``poses [t, 4, 4]`` (camera to world), ``valid``, ``rgb``;
    or a recording (``.npz`` or directory) with a ``feature_grid``. Without poses, frames
    do not share a world frame: one frame is used (``frame``, default 0).

    Returns:
        ``features [t, h, w, c]``, ``depth [t, H, W]``, ``intrinsics [4]``, and ``poses``,
        ``valid``, ``rgb`` (or None).
    """
    if not os.path.exists(path):
        raise FileNotFoundError(f"no observation at {path!r}")
    arrays = None
    if os.path.isfile(path):
        with NpzArrays(path) as f:
            if "features" in f.files:
                arrays = dict(f)
    if arrays is None:
        rec = read_recording(path)
        if rec.feature_grid is None:
            raise ValueError(
                f"{path}: the recording has no feature_grid (plan needs feature grids; compute "
                "them with a backbone first)"
            )
        arrays = dict(
            features=rec.feature_grid, depth=rec.depth, intrinsics=rec.intrinsics, rgb=rec.rgb
        )
    missing = [k for k in ("features", "depth", "intrinsics") if k not in arrays]
    if missing:
        raise ValueError(f"{path}: missing arrays {missing} (an observation needs all three)")
    feats, depth = np.asarray(arrays["features"]), np.asarray(arrays["depth"])
    if feats.ndim == 3:
        feats, depth = feats[None], depth[None] if depth.ndim == 2 else depth
    if feats.ndim != 4 or depth.ndim != 3 or len(depth) != len(feats):
        raise ValueError(
            f"{path}: features must be [t, h, w, c] and depth [t, H, W] with the same t, got "
            f"{feats.shape} and {depth.shape}"
        )
    depth = metres(depth, path)
    out = dict(
        features=feats.astype(np.float32),
        depth=depth,
        intrinsics=np.asarray(arrays["intrinsics"], np.float32),
        poses=arrays.get("poses"),
        valid=arrays.get("valid"),
        rgb=arrays.get("rgb"),
    )
    for k, frame_ndim in (("valid", 2), ("rgb", 3)):
        if out[k] is not None and out[k].ndim == frame_ndim:
            out[k] = out[k][None]
    if out["poses"] is None:
        t = len(feats)
        frame = 0 if frame is None else frame
        if not -t <= frame < t:
            raise ValueError(f"--frame must be in [0, {t}), got {frame}")
        frame %= t
        for k in ("features", "depth", "valid", "rgb"):
            if out[k] is not None:
                out[k] = out[k][frame : frame + 1]
    elif frame is not None:
        raise ValueError(
            "--frame selects one view of an observation without poses; this one has poses "
            "(all its frames make the map)"
        )
    return out


def read_trajectory(path: str, source) -> np.ndarray:
    """Held positions ``[t, 3]`` (camera frame, metres) for ``source``'s frames.

    A CSV with columns ``frame,x,y,z`` (a header row; rows matched to the recording by
    frame number; extra rows ignored) or an ``.npy`` ``[t, 3]`` in frame order. Every frame
    needs exactly one row: a missing one is an error (NaN marks a frame where the position
    is unknown), and so is a frame listed twice.
    """
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no trajectory file {path!r}")
    t = len(source)
    if path.endswith(".npy"):
        pos = load_npy(path)
        if pos.shape != (t, 3):
            raise ValueError(
                f"{path}: expected [{t}, 3] positions for {source.path}, got {pos.shape}"
            )
        return pos.astype(np.float32)
    from jaxrisk.readers.tables import read_rows

    try:
        table = read_rows(path, ("frame", "x", "y", "z"))
    except ValueError as err:
        raise ValueError(f"{err} (expected columns frame,x,y,z)") from err
    rows, lines = {}, {}
    for n, row in table:
        try:
            frame = int(row["frame"])
            rows_xyz = [float(row[k]) for k in ("x", "y", "z")]
        except (TypeError, ValueError) as err:
            raise ValueError(f"{path}:{n}: not a number in {row}") from err
        if frame in rows:
            raise ValueError(
                f"{path}:{n}: frame {frame} is listed again (first at line {lines[frame]}); "
                "give one position per frame"
            )
        rows[frame], lines[frame] = rows_xyz, n
    missing = [int(k) for k in source.numbers if int(k) not in rows]
    if missing:
        raise ValueError(
            f"{path}: no position for frames {missing[:5]}{' ...' if len(missing) > 5 else ''} "
            f"of {source.path} (write NaN where the position is unknown)"
        )
    return np.array([rows[int(k)] for k in source.numbers], np.float32)


def auto_mask(path: str, tolerance: float = 8.0) -> np.ndarray:
    """The object in a reference image on a uniform background, as ``[H, W]`` bool.

    A transparent PNG's alpha is its mask. Otherwise the background colour is the median
    of the image border, which must be one colour (≥ 95 % of border pixels within
    ``tolerance`` on every channel; a white sheet, as in the original authors' rule of
    "not white"); the object is every pixel farther from it than ``tolerance``.

    Raises:
        ValueError: no uniform background, or no object pixels: give a mask file.
    """
    img = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if img is None:
        raise FileNotFoundError(f"cannot read image {path!r}")
    if img.ndim == 3 and img.shape[2] == 4 and (img[..., 3] < 250).any():
        mask = img[..., 3] > 2
    else:
        colour = (img if img.ndim == 3 else img[..., None])[..., :3].astype(np.float32)
        border = np.concatenate(
            [colour[0], colour[-1], colour[1:-1, 0], colour[1:-1, -1]]
        )  # [n, ch]
        background = np.median(border, axis=0)
        uniform = np.mean(np.abs(border - background).max(-1) <= tolerance)
        if uniform < 0.95:
            raise ValueError(
                f"{path}: no uniform background for an automatic mask (only {uniform:.0%} of "
                "its border is one colour): give --held-mask with a mask image"
            )
        mask = np.abs(colour - background).max(-1) > tolerance
    if mask.mean() < 0.001 or mask.all():
        raise ValueError(
            f"{path}: the automatic mask covers {mask.mean():.1%} of the image: give --held-mask"
        )
    return mask

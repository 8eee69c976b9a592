"""Objects detected from a top-down observation: what a learned policy sees.

The planners work from a rendered, noisy depth map and its feature grid; so do the
learned policies, through this module: the table is the observation's median depth,
everything more than ``min_height`` above it is an object, and each connected region
(8-neighbourhood, missing returns beside an object bridged, at least ``min_pixels``)
becomes one detection — its centre and extent from the back-projected valid points, its
height above the table, its feature the mean of the feature cells over it. Touching
objects merge, a thin object can be missed: the policy gets exactly what the camera gives, never the
simulator's boxes.
"""

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from jaxrisk.core.geometry import back_project


@dataclass(frozen=True)
class Detections:
    """Objects seen in one frame.

    Attributes:
        centre: ``[K, 2]`` camera-frame (x, y) of each object's top, metres.
        size: ``[K, 3]`` its extent in x and y and its height above the table, metres.
        feature: ``[K, c]`` unit mean feature of the cells over it.
        table_depth: the table plane's depth (m), the frame's median valid depth.
    """

    centre: np.ndarray
    size: np.ndarray
    feature: np.ndarray
    table_depth: float

    def __len__(self) -> int:
        return len(self.centre)

    def nearest(self, xy) -> int | None:
        """The detection whose centre is nearest ``xy`` ``[2]`` (None: nothing seen)."""
        if not len(self):
            return None
        return int(np.argmin(np.linalg.norm(self.centre - np.asarray(xy)[None], axis=1)))


def detect_objects(
    depth: np.ndarray,
    features: np.ndarray,
    intrinsics,
    *,
    min_height: float = 0.01,
    min_pixels: int = 6,
) -> Detections:
    """Detect the objects on a table seen from above.

    Args:
        depth: ``[H, W]`` metres; ``0``/non-finite are missing returns (never objects).
        features: ``[h, w, c]`` the frame's feature grid (``H`` a multiple of ``h``).
        intrinsics: ``(fx, fy, cx, cy)`` of the depth image.
        min_height: how far above the table plane a point must be to be an object (m).
        min_pixels: the smallest region kept (smaller ones are sensor noise).

    Returns:
        :class:`Detections`, ordered by region label (row-major first pixel).
    """
    depth = np.asarray(depth, np.float64)
    features = np.asarray(features, np.float32)
    if depth.ndim != 2:
        raise ValueError(f"depth must be [H, W], got shape {depth.shape}")
    if features.ndim != 3:
        raise ValueError(f"features must be [h, w, c], got shape {features.shape}")
    (h_px, w_px), (h, w, c) = depth.shape, features.shape
    if h_px % h or w_px % w or h_px // h != w_px // w:
        raise ValueError(
            f"the feature grid {h}×{w} must tile the depth image {h_px}×{w_px} in square cells"
        )
    valid = np.isfinite(depth) & (depth > 0)
    empty = Detections(np.zeros((0, 2)), np.zeros((0, 3)), np.zeros((0, c), np.float32), 0.0)
    if not valid.any():
        return empty
    table = float(np.median(depth[valid]))
    above = valid & (depth < table - min_height)
    eight = np.ones((3, 3), bool)
    bridged = above | (~valid & ndimage.binary_dilation(above, eight))  # holes in an object
    labels, n = ndimage.label(bridged, structure=eight)
    labels = np.where(above, labels, 0)  # geometry and features from valid returns only
    if n == 0:
        return Detections(empty.centre, empty.size, empty.feature, table)
    points = back_project(np.where(valid, depth, table), np.asarray(intrinsics, np.float64))
    stride = h_px // h
    cell_labels = labels[stride // 2 :: stride, stride // 2 :: stride]  # region under a cell
    pixel = np.asarray(intrinsics, np.float64)[0]
    centres, sizes, feats = [], [], []
    for k in range(1, n + 1):
        region = labels == k
        if region.sum() < min_pixels:
            continue
        xy = points[region][:, :2]
        top = float(np.median(depth[region]))
        footprint = top / pixel  # one pixel's width on the object's top
        lo, hi = xy.min(0), xy.max(0)
        cells = cell_labels == k
        if cells.any():
            f = features[cells].mean(0)
        else:  # smaller than a cell: the cell under its centre pixel
            r, q = np.argwhere(region).mean(0) // stride
            f = features[min(int(r), h - 1), min(int(q), w - 1)]
        centres.append((lo + hi) / 2)
        sizes.append([*(hi - lo + footprint), table - top])
        feats.append(f / max(float(np.linalg.norm(f)), 1e-12))
    if not centres:
        return Detections(empty.centre, empty.size, empty.feature, table)
    return Detections(np.asarray(centres), np.asarray(sizes), np.asarray(feats, np.float32), table)

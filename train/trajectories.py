"""Recordings → trajectories → central objects → per-frame distances.

- A **trajectory** is a maximal run of frames holding the same object id (pick → place).
- **Pick / place positions** are the held object's 3-D centroid in the trajectory's first
  and last frame where it is seen.
- A **central object** is any other object with a valid 3-D point within ``radius``
  (0.1 m) of the straight pick → place segment, in any frame of the trajectory. Support
  surfaces are never central (they get "safe at any distance" pairs instead).
- **Distances** are between 3-D centroids of valid-depth, back-projected mask points (as
  the original code), per frame; NaN where either object has no valid point.
"""

from dataclasses import dataclass

import numpy as np

from jaxrisk.core.geometry import back_project, valid_depth
from jaxrisk.readers.recording import Recording


@dataclass(frozen=True)
class Trajectory:
    """Frames ``[start, stop)`` of one recording during which object ``held`` is carried."""

    start: int
    stop: int
    held: int

    @property
    def frames(self) -> range:
        return range(self.start, self.stop)


def segment(held: np.ndarray, min_frames: int = 2) -> list[Trajectory]:
    """Maximal runs of equal, non-negative held ids at least ``min_frames`` long."""
    out, start = [], 0
    held = np.asarray(held)
    for i in range(1, len(held) + 1):
        if i == len(held) or held[i] != held[start]:
            if held[start] >= 0 and i - start >= min_frames:
                out.append(Trajectory(start, i, int(held[start])))
            start = i
    return out


def object_points(rec: Recording, frame: int, object_id: int) -> np.ndarray:
    """Valid-depth 3-D points ``[N, 3]`` of one object in one frame (zero/NaN depth skipped)."""
    depth = rec.depth[frame].astype(np.float64)
    keep = valid_depth(depth) & (rec.masks[frame] == object_id)
    return back_project(depth, rec.intrinsics)[keep]


def centroid(rec: Recording, frame: int, object_id: int) -> np.ndarray:
    pts = object_points(rec, frame, object_id)
    return pts.mean(axis=0) if len(pts) else np.full(3, np.nan)


def segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of each point ``[N, 3]`` to the segment a → b."""
    ab = b - a
    t = np.clip((points - a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=-1)


def pick_and_place(rec: Recording, traj: Trajectory) -> tuple[np.ndarray, np.ndarray] | None:
    seen = [centroid(rec, f, traj.held) for f in traj.frames]
    seen = [c for c in seen if np.all(np.isfinite(c))]
    return (seen[0], seen[-1]) if len(seen) >= 2 else None


def central_objects(
    rec: Recording, traj: Trajectory, radius: float = 0.1, support: frozenset[str] = frozenset()
) -> list[int]:
    """Ids of objects within ``radius`` of the pick → place segment (see module docstring)."""
    ends = pick_and_place(rec, traj)
    if ends is None:
        return []
    a, b = ends
    found = []
    for oid, cat in zip(rec.object_ids, rec.categories, strict=True):
        if oid == traj.held or cat.lower() in support:
            continue
        for f in traj.frames:
            pts = object_points(rec, f, int(oid))
            if len(pts) and segment_distance(pts, a, b).min() <= radius:
                found.append(int(oid))
                break
    return found


def distances(rec: Recording, traj: Trajectory, object_id: int) -> np.ndarray:
    """Per-frame centroid distance between the held object and ``object_id`` ``[T]``."""
    out = np.full(len(traj.frames), np.nan)
    for i, f in enumerate(traj.frames):
        d = np.linalg.norm(centroid(rec, f, traj.held) - centroid(rec, f, object_id))
        out[i] = d
    return out

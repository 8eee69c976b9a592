"""Feature-pair datasets: (held feature, scene feature) → Bézier control targets.

Per trajectory and central object: the per-frame distances become a CDF (``target``:
``frames``, every frame's distance as the paper, or ``closest``, the closest approach),
the CDF an exact Bézier fit (``targets``), and up to ``samples_per_pair`` frames where
both objects are seen give feature pairs with that target. Support surfaces in the
recording give pairs with the "safe at any distance" target (all control values 1).
Features are per-frame mask means (unit-normalised): the recording's ``object_features``
where present, else the mean of its ``feature_grid`` cells under the object's mask.
"""

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from jaxrisk.core.geometry import unit
from jaxrisk.prior.attributes import SUPPORT
from jaxrisk.readers.recording import Recording
from jaxrisk.train.targets import TARGETS, fit_bezier, trajectory_cdf
from jaxrisk.train.trajectories import Trajectory, central_objects, distances, segment
from jaxrisk.writers.progress import bar


def object_feature(rec: Recording, frame: int, object_id: int) -> np.ndarray | None:
    """Unit mask-mean feature of an object in a frame; None when it is not seen."""
    idx = int(np.nonzero(rec.object_ids == object_id)[0][0])
    if rec.object_features is not None:
        f = rec.object_features[frame, idx]
        if not np.all(np.isfinite(f)) or not np.any(f):
            return None
        if not np.any(rec.masks[frame] == object_id):
            return None
        return unit(f.astype(np.float64)).astype(np.float32)
    if rec.feature_grid is None:
        raise ValueError(f"{rec.source}: recording has neither object_features nor feature_grid")
    grid = rec.feature_grid[frame]
    h, w = grid.shape[:2]
    H, W = rec.masks.shape[1:]
    rows = (np.arange(h) * H + H // (2 * h)) // h
    cols = (np.arange(w) * W + W // (2 * w)) // w
    cells = rec.masks[frame][np.ix_(rows, cols)] == object_id  # mask at cell centres
    if not cells.any():
        return None
    return unit(grid[cells].mean(axis=0).astype(np.float64)).astype(np.float32)


@dataclass
class PairSet:
    """Rows of training pairs. ``trajectory`` is a global trajectory index."""

    held: np.ndarray  # [N, c]
    scene: np.ndarray  # [N, c]
    target: np.ndarray  # [N, n]
    trajectory: np.ndarray  # [N]
    held_category: np.ndarray  # [N] str
    scene_category: np.ndarray  # [N] str

    def __len__(self) -> int:
        return int(self.target.shape[0])

    def concat(self, other: "PairSet") -> "PairSet":
        """These rows, then ``other``'s."""
        return PairSet(
            *(np.concatenate([getattr(self, f), getattr(other, f)]) for f in PAIR_FIELDS)
        )

    def subset(self, keep: np.ndarray) -> "PairSet":
        return PairSet(*(getattr(self, f)[keep] for f in PAIR_FIELDS))


PAIR_FIELDS = ("held", "scene", "target", "trajectory", "held_category", "scene_category")


@dataclass
class TrajectoryRecord:
    """What the pipeline found for one (trajectory, central object) pair."""

    recording: int
    trajectory: Trajectory
    index: int  # global trajectory index
    held_category: str
    scene_category: str
    distances: np.ndarray
    cdf: np.ndarray | None
    ctrl: np.ndarray | None
    stats: dict = field(default_factory=dict)


def build_pairs(
    recordings: Iterable[Recording],
    *,
    max_distance: float = 0.5,
    controls: int = 10,
    samples_per_pair: int = 8,
    radius: float = 0.1,
    support: frozenset[str] = SUPPORT,
    seed: int = 0,
    progress: bool = True,
    target: str = "frames",
) -> tuple[PairSet, list[TrajectoryRecord]]:
    """Run the pipeline over recordings (any iterable: a generator keeps one in memory at
    a time); returns the pairs and per-pair records.

    ``target``: what each (trajectory, object) CDF is of — ``frames`` (every frame's
    distance: the paper's) or ``closest`` (the trajectory's closest approach).
    """
    if target not in TARGETS:
        raise ValueError(f"target must be one of {TARGETS}, got {target!r}")
    rng = np.random.default_rng(seed)
    rows: dict[str, list] = {k: [] for k in ("held", "scene", "target", "trajectory", "hc", "sc")}
    records: list[TrajectoryRecord] = []
    index = 0
    for r, rec in enumerate(bar(recordings, desc="recordings", enabled=progress)):
        for traj in segment(rec.held):
            held_cat = rec.category_of(traj.held)
            pairs = [(oid, None) for oid in central_objects(rec, traj, radius, support)]
            pairs += [
                (int(oid), "support")
                for oid, cat in zip(rec.object_ids, rec.categories, strict=True)
                if cat.lower() in support and oid != traj.held
            ]
            for oid, kind in pairs:
                scene_cat = rec.category_of(oid)
                if kind == "support":
                    d, cdf = np.full(len(traj.frames), np.nan), None
                    ctrl = np.ones(controls)
                else:
                    d = distances(rec, traj, oid)
                    cdf = trajectory_cdf(d, max_distance, target)
                    ctrl = None if cdf is None else fit_bezier(cdf, controls).ctrl
                records.append(TrajectoryRecord(r, traj, index, held_cat, scene_cat, d, cdf, ctrl))
                if ctrl is None:
                    continue
                frames = [f for f in traj.frames]
                rng.shuffle(frames)
                taken = 0
                for f in frames:
                    a, b = object_feature(rec, f, traj.held), object_feature(rec, f, oid)
                    if a is None or b is None:
                        continue  # empty mask in this frame
                    rows["held"].append(a), rows["scene"].append(b)
                    rows["target"].append(ctrl.astype(np.float32)), rows["trajectory"].append(index)
                    rows["hc"].append(held_cat), rows["sc"].append(scene_cat)
                    taken += 1
                    if taken == samples_per_pair:
                        break
            index += 1
    if not rows["held"]:
        raise ValueError(
            "the recordings gave no training pair (no trajectory with a central object)"
        )
    if not any(rec.cdf is not None for rec in records):
        raise ValueError(
            "the recordings gave no trajectory pair with a measured distance CDF (only "
            f"support surfaces, {len(records)} of them): no trajectory passes an object "
            "within the central radius — check the depth unit and the masks"
        )
    pairs = PairSet(
        np.stack(rows["held"]),
        np.stack(rows["scene"]),
        np.stack(rows["target"]),
        np.array(rows["trajectory"]),
        np.array(rows["hc"]),
        np.array(rows["sc"]),
    )
    return pairs, records


def split_by_trajectory(
    trajectory: np.ndarray, val_fraction: float = 0.2, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Boolean train/val row masks; every trajectory's rows fall on one side only."""
    ids = np.unique(trajectory)
    rng = np.random.default_rng(seed)
    val_ids = rng.choice(ids, size=max(1, int(round(val_fraction * len(ids)))), replace=False)
    val = np.isin(trajectory, val_ids)
    return ~val, val


def split_by_pairs(
    held: np.ndarray, scene: np.ndarray, fraction: float = 0.1, seed: int = 0
) -> np.ndarray:
    """Row mask of held-out *category pairs* (unordered): none of their rows train."""
    keys = np.array(["\x00".join(sorted(p)) for p in zip(held, scene, strict=True)])
    unique = np.unique(keys)
    rng = np.random.default_rng(seed)
    out = rng.choice(unique, size=max(1, int(round(fraction * len(unique)))), replace=False)
    return np.isin(keys, out)


def object_views(recordings) -> dict[str, list[np.ndarray]]:
    """Every per-frame object feature, by category."""
    views: dict[str, list[np.ndarray]] = {}
    for rec in recordings:
        for oid, cat in zip(rec.object_ids, rec.categories, strict=True):
            for f in range(rec.frames):
                x = object_feature(rec, f, int(oid))
                if x is not None:
                    views.setdefault(cat, []).append(x)
    return views


class ViewSample:
    """At most ``per_category`` object views of each category, drawn uniformly from every
    view added (reservoir sampling, seeded): the object LUT's input from a stream of
    recordings without holding all of their views."""

    def __init__(self, per_category: int, seed: int = 0):
        self.per_category = int(per_category)
        self._rng = np.random.default_rng([seed, 0x5A3])
        self._kept: dict[str, list[np.ndarray]] = {}
        self._seen: dict[str, int] = {}

    def add(self, rec: Recording) -> None:
        """Offer every view of ``rec``'s objects."""
        for cat, views in object_views([rec]).items():
            kept = self._kept.setdefault(cat, [])
            for x in views:
                seen = self._seen.get(cat, 0)
                if len(kept) < self.per_category:
                    kept.append(x)
                else:
                    j = int(self._rng.integers(seen + 1))
                    if j < self.per_category:
                        kept[j] = x
                self._seen[cat] = seen + 1

    def views(self) -> dict[str, np.ndarray]:
        """The kept views by category."""
        return {cat: np.stack(v) for cat, v in self._kept.items()}

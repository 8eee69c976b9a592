"""The trajectory protocol on your own recordings: your demonstrations are the reference.

Every carry in a recording (a run of frames holding one object id, as ``jaxrisk train``
reads them) is one case: its held object's 3-D centroid per frame is the demonstration;
the frame before the pick (or the first carried frame, without the held object's pixels)
is the observation whose risk map the planners plan on, from the first to the last
position of the carry. There are no raters here: each path is judged against the
demonstration (DTW in 3-D, :mod:`.dtw`) and on the map (closest clearance to the α-balls,
length, goal reached). The recordings must carry feature grids (``feature_grid``), as the
project's recording format does.
"""

import jax
import numpy as np
from tqdm import tqdm

from jaxrisk.core.buffer import buffer_radii, clearance
from jaxrisk.core.bundle import ModelBundle
from jaxrisk.core.config import ScoreConfig
from jaxrisk.core.mapper import risk_map
from jaxrisk.core.values import FrameQuantile
from jaxrisk.evaluate.dtw import best_share, dtw_cm
from jaxrisk.evaluate.trajectory_protocol import TrajectoryProtocol, planned_paths
from jaxrisk.io.recording import Recording, read_recording
from jaxrisk.plan.costs import held_object
from jaxrisk.train.trajectories import centroid, segment


def recorded_cases(rec: Recording, name: str) -> list[dict]:
    """The carries of one recording: held category, demonstration ``[T, 3]`` and the
    observation (``features [1, h, w, c]``, ``depth``, ``valid``, ``intrinsics``)."""
    if rec.feature_grid is None:
        raise ValueError(
            f"{name}: the recording has no feature grids (feature_grid); the evaluation "
            "builds its risk maps from them"
        )
    cases = []
    for traj in segment(rec.held):
        seen = np.array([centroid(rec, f, traj.held) for f in traj.frames])
        seen = seen[np.all(np.isfinite(seen), axis=-1)]
        if len(seen) < 2 or np.linalg.norm(seen[-1] - seen[0]) < 1e-3:
            continue  # the held object is not seen moving: nothing to compare with
        before = traj.start - 1
        frame = before if before >= 0 and rec.held[before] < 0 else traj.start
        cases.append(
            dict(
                recording=name,
                frames=[traj.start, traj.stop],
                held=rec.category_of(traj.held),
                reference=seen,
                observation=dict(
                    features=rec.feature_grid[frame][None],
                    depth=rec.depth[frame][None],
                    valid=(rec.masks[frame] != traj.held)[None],
                    intrinsics=rec.intrinsics,
                ),
            )
        )
    return cases


def _map_clearance(one, buffer, path: np.ndarray) -> float:
    """The closest clearance (m) of a path to the map's α-balls (−inf: inside one)."""
    c = jax.device_get(clearance(one, buffer, np.asarray(path, np.float32)[:, None]))
    return float(np.min(c))


def recordings_protocol(
    bundle: ModelBundle,
    paths: list[str],
    protocol: TrajectoryProtocol = TrajectoryProtocol(),
    *,
    seed: int = 0,
    progress: bool = True,
) -> dict:
    """Plan every carry of every recording; returns ``dict(config, methods, cases)``."""
    config = ScoreConfig(frame_stat=FrameQuantile(protocol.quantile))
    cases, rows = [], {}
    for path in tqdm(paths, desc="recordings", disable=not progress):
        for case in recorded_cases(read_recording(path), str(path)):
            obs, ref = case.pop("observation"), case.pop("reference")
            rmap = risk_map(bundle, obs["features"], obs["depth"], [case["held"]],
                            intrinsics=obs["intrinsics"], valid=obs["valid"],
                            config=config)  # fmt: skip
            one = held_object(rmap, 0)
            buffer = buffer_radii(one, protocol.alpha)
            planned = planned_paths(one, ref[0], ref[-1], len(ref) - 1, protocol, seed)
            case.update(failed=planned["failed"], methods={})
            for method, p in (("demonstration", ref), *planned["paths"].items()):
                miss = float(np.linalg.norm(p[-1] - ref[-1]))
                gap = _map_clearance(one, buffer, p)
                m = dict(
                    dtw_cm=dtw_cm(p, ref, protocol.dtw_points, dims=3),
                    map_clearance=gap if np.isfinite(gap) else None,  # None: never-safe ball
                    length=float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=-1))),
                    goal_miss=miss,
                    reached=miss <= 0.02,
                    failed=method in planned["failed"],
                )
                rows.setdefault(method, []).append(m)
                case["methods"][method] = dict(m, path=np.round(p, 5).tolist())
            cases.append(case)
    if not cases:
        raise ValueError(
            "no carry to evaluate in the recordings: none holds an object that is seen "
            "moving (held ids ≥ 0 over ≥ 2 frames with valid depth)"
        )
    return dict(
        config=dict(protocol.__dict__, seed=seed, recordings=[str(p) for p in paths]),
        methods={m: recorded_summary(v) for m, v in rows.items()},
        cases=cases,
    )


def recorded_summary(rows: list[dict]) -> dict:
    """DTW median / best-95 % mean, map clearance, length, goal reached, failures."""
    dtw = [r["dtw_cm"] for r in rows]
    gaps = [r["map_clearance"] for r in rows]
    finite = [g for g in gaps if g is not None]
    return dict(
        cases=len(rows),
        dtw_median_cm=float(np.median(dtw)),
        dtw_mean_best95_cm=float(np.mean(best_share(dtw))),
        map_clearance_median_m=float(np.median(finite)) if finite else None,
        inside_balls=int(sum(1 for g in gaps if g is None or g < 0)),
        length_mean_m=float(np.mean([r["length"] for r in rows])),
        reached=int(sum(r["reached"] for r in rows)),
        failed=int(sum(r["failed"] for r in rows)),
    )

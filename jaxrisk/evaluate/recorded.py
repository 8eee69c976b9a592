"""The trajectory protocol on your own recordings: your demonstrations are the reference.

Every carry in a recording is one case: the held object's 3-D position per frame is the
demonstration; one frame at its start is the observation whose risk map the planners plan
on, from the first to the last position of the carry. There are no raters here: each path
is judged against the demonstration (DTW in 3-D, :mod:`.dtw`) and on the map (closest
clearance to the α-balls, length, goal reached).

Two ways in (:class:`Carries`, one per recording):

- :func:`project_carries`: the project's format (``.npz`` or a folder with ``meta.json``).
  A carry is a run of frames holding one object id (as ``jaxrisk train`` reads them), its
  position the centroid of its mask; the observation is the frame before the pick (else
  the first carried frame) without the held object's pixels; its category is the
  recording's. Features: the recording's ``feature_grid``, or a backbone's of its RGB.
- :func:`source_carries`: any opened recording (:func:`jaxrisk.readers.sources.open_recording`:
  the original authors' folders, videos with depth, TUM, ROS 2 bags) with held positions
  per frame (its own, a ``--held-trajectory`` file, pose streams or masks). A carry is a run
  of ≥ 2 frames with a known position (a NaN position ends a run); the observation is the
  run's first frame, without the points within ``exclude`` of the held position (its own
  surface); the held category is given; features come from a backbone.
"""

from collections.abc import Callable
from dataclasses import dataclass

import jax
import numpy as np

from jaxrisk.core.bundle import ModelBundle
from jaxrisk.core.config import ScoreConfig
from jaxrisk.core.geometry import back_project, valid_depth
from jaxrisk.core.inputs import held_objects
from jaxrisk.core.values import FrameQuantile
from jaxrisk.evaluate.dtw import best_share, dtw_cm
from jaxrisk.evaluate.trajectory_protocol import TrajectoryProtocol, planned_paths
from jaxrisk.maps.buffer import buffer_radii, clearance
from jaxrisk.maps.build import build_risk_map
from jaxrisk.plan.costs import held_object
from jaxrisk.readers.recording import Recording, read_recording
from jaxrisk.train.trajectories import centroid, segment
from jaxrisk.writers.atomic import json_number
from jaxrisk.writers.progress import bar

Features = Callable[[np.ndarray], np.ndarray]  # rgb [H, W, 3] → grid [1, h, w, c]


@dataclass(frozen=True)
class Carries:
    """One recording's carries, read when the protocol reaches it: ``read()`` returns the
    cases (held category, demonstration ``reference [T, 3]``, frames and ``observation``:
    ``features [1, h, w, c]``, ``depth [1, H, W]``, ``valid [1, H, W]``, ``intrinsics``)."""

    name: str
    read: Callable[[], list[dict]]


def project_carries(path, features: Features | None = None, name: str | None = None) -> Carries:
    """The carries of a recording in the project's format; ``features`` (a backbone on the
    recording's RGB) replaces its feature grids when given; ``name`` (default: the path)
    names its cases (a recording found under a dataset root: its folder below the root)."""
    name = str(path) if name is None else name
    return Carries(name, lambda: recorded_cases(read_recording(path), name, features))


def recorded_cases(rec: Recording, name: str, features: Features | None = None) -> list[dict]:
    """The carries of one project recording (see the module docstring)."""
    if features is None and rec.feature_grid is None:
        raise ValueError(
            f"{name}: the recording has no feature grids (feature_grid); the evaluation "
            "builds its risk maps from them (give a backbone, --backbone, to compute them "
            "from its RGB)"
        )
    if features is not None and rec.rgb is None:
        raise ValueError(f"{name}: the recording has no RGB frames for the backbone")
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
                    features=(
                        rec.feature_grid[frame][None]
                        if features is None
                        else np.asarray(features(rec.rgb[frame]))
                    ),
                    depth=rec.depth[frame][None],
                    valid=(rec.masks[frame] != traj.held)[None],
                    intrinsics=rec.intrinsics,
                ),
            )
        )
    return cases


def source_carries(
    source,
    held: str,
    features: Features,
    positions: np.ndarray | None = None,
    exclude: float = 0.06,
) -> Carries:
    """The carries of any opened recording (see the module docstring).

    Args:
        source: a :class:`jaxrisk.readers.frames.FrameSource` with RGB, depth and intrinsics.
        held: the held object's category.
        features: the backbone: ``rgb [H, W, 3]`` → unit feature grid ``[1, h, w, c]``.
        positions: ``[t, 3]`` held positions (camera frame, metres; NaN: unknown), else the
            source's own (``has_held``).
        exclude: the observation's points within this distance (m) of the held position
            are the held object itself: left out of the map.
    """
    where = source.path
    if not source.has_rgb or not source.has_depth:
        raise ValueError(f"{where}: the evaluation needs colour and depth frames")
    if source.intrinsics is None:
        raise ValueError(f"{where}: no camera intrinsics: give --intrinsics fx,fy,cx,cy")
    if positions is None and not source.has_held:
        raise ValueError(
            f"{where}: no held-object positions: give --held-trajectory, --held-masks or "
            "--held-pose with --camera-pose"
        )
    if positions is not None and np.shape(positions) != (len(source), 3):
        raise ValueError(
            f"{where}: positions must be [{len(source)}, 3], got {np.shape(positions)}"
        )
    if not np.isfinite(exclude) or exclude < 0:
        raise ValueError(f"exclude must be a distance ≥ 0 (m), got {exclude!r}")
    return Carries(where, lambda: _source_cases(source, held, features, positions, exclude))


def _source_cases(source, held, features, positions, exclude) -> list[dict]:
    seen, starts = [], {}
    for i, frame in enumerate(source.frames()):
        p = frame.held_position if positions is None else positions[i]
        p = np.full(3, np.nan) if p is None else np.asarray(p, np.float64)
        if np.all(np.isfinite(p)) and (i == 0 or not np.all(np.isfinite(seen[-1]))):
            starts[i] = (frame.rgb, frame.depth)  # only each run's first frame is kept
        seen.append(p)
    seen = np.asarray(seen).reshape(-1, 3)
    known = np.all(np.isfinite(seen), axis=-1)
    k = np.asarray(source.intrinsics, np.float32)
    cases = []
    for start, (rgb, depth) in starts.items():
        stop = start + int(np.argmin(np.append(known[start:], False)))
        ref = seen[start:stop]
        if len(ref) < 2 or np.linalg.norm(ref[-1] - ref[0]) < 1e-3:
            continue  # the held object is not seen moving
        depth = np.asarray(depth, np.float32)
        points = back_project(np.nan_to_num(depth).astype(np.float64), k)
        own = np.linalg.norm(points - ref[0], axis=-1) <= exclude
        observation = dict(
            features=np.asarray(features(rgb)),
            depth=depth[None],
            valid=(valid_depth(depth) & ~own)[None],
            intrinsics=k,
        )
        cases.append(
            dict(
                recording=source.path,
                frames=[start, stop],
                held=held,
                reference=ref,
                observation=observation,
            )
        )
    return cases


def _map_clearance(one, buffer, path: np.ndarray) -> float:
    """The closest clearance (m) of a path to the map's α-balls (−inf: inside one)."""
    c = jax.device_get(clearance(one, buffer, np.asarray(path, np.float32)[:, None]))
    return float(np.min(c))


def recordings_protocol(
    bundle: ModelBundle,
    recordings: list,
    protocol: TrajectoryProtocol = TrajectoryProtocol(),
    *,
    seed: int = 0,
    progress: bool = True,
) -> dict:
    """Plan every carry of every recording; returns ``dict(config, methods, cases)``.

    Args:
        recordings: :class:`Carries` (or paths of project recordings with feature grids).
    """
    config = ScoreConfig(frame_stat=FrameQuantile(protocol.quantile))
    recordings = [r if isinstance(r, Carries) else project_carries(r) for r in recordings]
    cases, rows = [], {}
    for carries in bar(recordings, desc="recordings", enabled=progress):
        for case in carries.read():
            obs, ref = case.pop("observation"), case.pop("reference")
            try:
                rmap = build_risk_map(
                    bundle,
                    obs["features"],
                    obs["depth"],
                    held_objects(bundle, names=[case["held"]]),
                    intrinsics=obs["intrinsics"],
                    valid=obs["valid"],
                    config=config,
                )
            except ValueError as err:  # e.g. a held category the bundle does not know
                raise ValueError(
                    f"recording {carries.name!r}, held {case['held']!r}: {err}"
                ) from err
            one = held_object(rmap, 0)
            buffer = buffer_radii(one, protocol.alpha)
            planned = planned_paths(one, ref[0], ref[-1], len(ref) - 1, protocol, seed)
            case.update(failed=planned["failed"], methods={})
            for method, p in (("demonstration", ref), *planned["paths"].items()):
                miss = float(np.linalg.norm(p[-1] - ref[-1]))
                gap = _map_clearance(one, buffer, p)
                m = dict(
                    dtw_cm=dtw_cm(p, ref, protocol.dtw_points, dims=3),
                    map_clearance=json_number(gap),  # None: never-safe ball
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
            "moving (held over ≥ 2 frames with a known position)"
        )
    return dict(
        config=dict(protocol.__dict__, seed=seed, recordings=[r.name for r in recordings]),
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

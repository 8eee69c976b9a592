"""Score recordings of any length in bounded memory: frames in fixed-size chunks.

Each recording is read ``chunk`` frames at a time (the last chunk padded with invalid
frames, so one program serves every chunk), scored by an RGB-D scorer, and only the
per-frame values are kept; trajectory values and the ranking are computed from them per
recording (on its own length, so frame selections such as ``first_last`` mean what they
say). Memory is bounded by ``chunk``, not by the recording's length.
"""

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import jax.numpy as jnp
import numpy as np

from jaxrisk.readers.frames import Chunk, FrameSource
from jaxrisk.writers.names import unique_names


@dataclass
class RecordingScores:
    """Scores of recordings that may differ in length.

    Attributes:
        names: recording names (unique: ``name``, ``name-2``, ... where two collide).
        numbers, stamps: per recording, ``[t_i]`` frame numbers and time stamps (s).
        frame_values, frame_valid: per recording, ``[t_i, m]``.
        trajectory_values, trajectory_valid: ``[b, m]``.
        ranking: ``[b, m]``: ``ranking[i, j]`` is the i-th safest recording for held object j.
        timings: seconds per stage (``read``, ``first call`` — compilation included —,
            ``score``) and ``frames``.
    """

    names: list[str]
    numbers: list[np.ndarray]
    stamps: list[np.ndarray]
    frame_values: list[np.ndarray]
    frame_valid: list[np.ndarray]
    trajectory_values: np.ndarray
    trajectory_valid: np.ndarray
    ranking: np.ndarray
    timings: dict = field(default_factory=dict)


def _padded(chunk: Chunk, size: int, m: int) -> dict:
    n = len(chunk)
    pad = size - n

    def grow(x, fill):
        if pad == 0:
            return x
        extra = np.repeat(x[-1:], pad, axis=0)
        if fill is not None:
            extra[...] = fill
        return np.concatenate([x, extra])

    depth = grow(chunk.depth, np.nan)
    features = None if chunk.features is None else grow(chunk.features, 0.0)[None]
    if chunk.held_position is None:
        pos = np.full((size, m, 3), np.nan, np.float32)
    else:
        pos = np.repeat(grow(chunk.held_position, np.nan)[:, None, :], m, axis=1)
    rgb = None if chunk.rgb is None else grow(chunk.rgb, None)[None]
    return dict(rgb=rgb, features=features, depth=depth[None], held_position=pos[None])


class GridScorer:
    """A :class:`jaxrisk.Scorer` scoring recordings on their own feature grids (no backbone).

    Called as an RGB-D scorer is, with the chunk's ``features [b, t, h, w, c]`` in place of
    its colour frames; ``inputs`` tells :func:`score_recordings` which stream to pass.

    Args:
        scorer: the :class:`jaxrisk.Scorer` (its bundle and config).
    """

    inputs = "features"
    backbone = None

    def __init__(self, scorer):
        self.scorer = scorer

    def __call__(self, features, depth, held, **kwargs):
        return self.scorer(features, depth, held, **kwargs)


def needs_features(source: FrameSource) -> None:
    """Raise a ValueError when ``source`` carries no feature grid of its own."""
    if not source.has_features:
        raise ValueError(
            f"{source.path}: no feature grid (a recording of kind {source.kind} without "
            "feature_grid); "
            "without --backbone every recording must carry its own features — give --backbone "
            "to compute them from its RGB frames"
        )


def check_scorable(
    source: FrameSource, distance: str, positions, inputs: str = "rgb", rgb: bool = False
) -> None:
    """Raise a ValueError when ``source`` lacks what ``distance`` and the scorer need.

    Args:
        source: the opened recording.
        distance: ``euclidean`` or ``depth``.
        positions: held positions given for it (or None).
        inputs: ``rgb`` (a backbone scorer) or ``features`` (:class:`GridScorer`).
        rgb: colour frames are needed anyway (pictures, videos, point clouds).
    """
    if inputs == "features":
        needs_features(source)
    if (inputs == "rgb" or rgb) and not source.has_rgb:
        why = "the backbone needs RGB" if inputs == "rgb" else "pictures need colour frames"
        raise ValueError(f"{source.path}: no colour frames; {why}")
    if not source.has_depth:
        raise ValueError(
            f"{source.path}: no depth (a {source.kind} recording without depth frames; for a "
            "video give --depth DIR)"
        )
    if distance == "euclidean":
        if source.intrinsics is None:
            raise ValueError(f"{source.path}: no intrinsics (euclidean distance needs them)")
        if not source.has_held and positions is None:
            raise ValueError(
                f"{source.path}: no held-object positions, which euclidean distance needs: "
                "give --held-masks DIR, --held-trajectory FILE or --held-pose with --camera-pose, "
                "or use --distance depth"
            )


def score_recordings(
    scorer,
    sources: list[FrameSource],
    held,
    *,
    chunk: int = 16,
    positions: list[np.ndarray | None] | None = None,
    progress: bool = True,
    on_chunk: Callable | None = None,
) -> RecordingScores:
    """Score each recording chunk by chunk with an RGB-D scorer.

    Args:
        scorer: a :class:`jaxrisk.RGBDScorer` (anything called as one, with ``.scorer.config``),
            or a :class:`GridScorer` to score the recordings' own feature grids.
        sources: opened recordings (:func:`jaxrisk.readers.sources.open_recording`).
        held: :class:`jaxrisk.HeldObjects` (m objects, each scored on every frame).
        chunk: frames per compiled call; memory grows with it, not with the length.
        positions: per source, ``[t_i, 3]`` held positions in the camera frame overriding the
            source's own (or None).
        progress: a progress bar on stderr (when it is a terminal).
        on_chunk: called as ``on_chunk(i, chunk, result)`` after each chunk of source ``i``
            (``result`` is the scorer's, padded frames dropped by the caller's slicing).

    Returns:
        :class:`RecordingScores`.
    """
    from jaxrisk.core.values import ranking, trajectory_values
    from jaxrisk.writers.progress import bar as progress_bar

    config = scorer.scorer.config
    inputs = getattr(scorer, "inputs", "rgb")
    positions = positions or [None] * len(sources)
    for source, pos in zip(sources, positions, strict=True):
        check_scorable(source, config.distance, pos, inputs)
    m = held.m
    timings = {"read": 0.0, "first call": 0.0, "score": 0.0, "frames": 0}
    values, valid, corrupt = [], [], []
    bar = progress_bar(
        total=sum(len(s) for s in sources),
        desc="frames",
        unit="frame",
        enabled=progress and sys.stderr.isatty(),
        records=progress,
    )
    first = True
    with bar:
        for i, source in enumerate(sources):
            frame_values, frame_valid, frame_corrupt = [], [], []
            start = time.perf_counter()
            for part in source.chunks(chunk):
                if positions[i] is not None:
                    offset = sum(len(v) for v in frame_values)
                    part = Chunk(
                        **{**vars(part), "held_position": positions[i][offset : offset + len(part)]}
                    )
                arrays = _padded(part, chunk, m)
                timings["read"] += time.perf_counter() - start
                start = time.perf_counter()
                result = scorer(
                    arrays[inputs],
                    arrays["depth"],
                    held,
                    intrinsics=None if source.intrinsics is None else source.intrinsics[None],
                    held_position=arrays["held_position"],
                )
                n = len(part)
                frame_values.append(np.asarray(result.frame_values)[0, :n])
                frame_valid.append(np.asarray(result.frame_valid)[0, :n])
                bad = result.frame_corrupt
                frame_corrupt.append(
                    np.zeros_like(frame_valid[-1]) if bad is None else np.asarray(bad)[0, :n]
                )
                timings["first call" if first else "score"] += time.perf_counter() - start
                first = False
                if on_chunk is not None:
                    on_chunk(i, part, result)
                bar.update(n)
                start = time.perf_counter()
            values.append(np.concatenate(frame_values))
            valid.append(np.concatenate(frame_valid))
            corrupt.append(np.concatenate(frame_corrupt))
            timings["frames"] += len(values[-1])
    traj, traj_valid = [], []
    for v, ok, bad in zip(values, valid, corrupt, strict=True):
        counted = jnp.asarray(ok | bad)[None]  # corrupt frames count, at EMPTY_RISK
        t = trajectory_values(jnp.asarray(v)[None], counted, config.trajectory_stat)
        traj.append(np.asarray(t)[0])
        traj_valid.append(ok.any(axis=0))
    traj = np.stack(traj)
    return RecordingScores(
        names=unique_names([s.name for s in sources]),
        numbers=[s.numbers for s in sources],
        stamps=[s.stamps for s in sources],
        frame_values=values,
        frame_valid=valid,
        trajectory_values=traj,
        trajectory_valid=np.stack(traj_valid),
        ranking=np.asarray(ranking(jnp.asarray(traj))),
        timings=timings,
    )

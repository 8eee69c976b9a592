"""``jaxrisk score`` on recordings of any kind: opened lazily, streamed in chunks, one output
set (``jaxrisk.writers.recording_outputs``) swapped in whole when complete."""

import contextlib
import os
import time

from jaxrisk.cli.help import check_output_set
from jaxrisk.cli.logs import log
from jaxrisk.cli.models import grid_scorer_from_args, held_from_args, rgbd_from_args
from jaxrisk.cli.options import check_rerun


def open_sources(args, paths: list[str] | None = None, option: str = "--input") -> list:
    """The recordings (``paths``, else ``args.input``; ``option`` names them in errors), with
    held positions from trajectories or pose streams."""
    from jaxrisk.readers.datasets import expand_inputs
    from jaxrisk.readers.observation import read_trajectory
    from jaxrisk.readers.poses import WithHeldPoses, camera_poses, read_stream
    from jaxrisk.readers.sources import WithHeldMasks, open_recording

    named = expand_inputs(args.input if paths is None else paths, option)
    paths = [path for _, path in named]
    n = len(paths)
    for flag, given in (
        ("--held-trajectory", args.held_trajectory),
        ("--held-pose", args.held_pose),
        ("--held-masks", args.held_masks),
    ):
        if given and len(given) != n:
            raise ValueError(f"give one {flag} per {option} ({n} recordings, {len(given)} given)")
    if args.held_pose and not args.camera_pose:
        raise ValueError("--held-pose needs --camera-pose (a 4 × 4 file, pose file or topic)")
    if args.camera_pose and len(args.camera_pose) not in (1, n):
        raise ValueError(f"give one --camera-pose, or one per {option} ({n})")
    options = dict(
        intrinsics=args.intrinsics,
        depth=args.depth,
        fps=args.fps,
        depth_scale=args.depth_scale,
        tolerance=args.tolerance,
        rgb_topic=args.rgb_topic,
        depth_topic=args.depth_topic,
        info_topic=args.info_topic,
    )
    sources = [open_recording(p, **options) for p in paths]
    for source, (label, _) in zip(sources, named, strict=True):
        source.label = label or source.label
    if args.held_pose:
        cams = args.camera_pose * n if len(args.camera_pose) == 1 else args.camera_pose
        sources = [
            WithHeldPoses(
                s,
                read_stream(h, s.path if s.kind == "ros2-bag" else None),  # topics: bags only
                camera_poses(c, s.path if s.kind == "ros2-bag" else None),
                tolerance=args.pose_tolerance,
                camera_frame=args.camera_frame,
            )
            for s, h, c in zip(sources, args.held_pose, cams, strict=True)
        ]
    if args.held_masks:
        sources = [WithHeldMasks(s, f) for s, f in zip(sources, args.held_masks, strict=True)]
    positions = None
    if args.held_trajectory:
        positions = [
            read_trajectory(f, s) for f, s in zip(args.held_trajectory, sources, strict=True)
        ]
    return sources, positions


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}{'' if n == 1 else 's'}"


def _describe(sources) -> None:
    for s in sources:
        log().info(s.describe())
        for line in s.dropped[:5]:
            log().info(f"  dropped: {line}")
        if len(s.dropped) > 5:
            log().info(f"  ... and {len(s.dropped) - 5} more dropped")


def _run_record(sources, names, scores, args) -> dict:
    return dict(
        held=list(names),
        distance=args.distance,
        chunk=args.chunk,
        timings={k: round(v, 4) if isinstance(v, float) else v for k, v in scores.timings.items()},
        recordings=[
            dict(
                name=name,
                path=s.path,
                kind=s.kind,
                frames=len(s),
                size=list(s.size),
                intrinsics=None if s.intrinsics is None else [float(x) for x in s.intrinsics],
                conventions=s.conventions,
                dropped=len(s.dropped),
                dropped_frames=s.dropped[:100],
            )
            for name, s in zip(scores.names, sources, strict=True)
        ],
    )


class _NoRerun:
    def chain(self, on_chunk):
        return on_chunk

    def finish(self, scores) -> None:
        pass


@contextlib.contextmanager
def rerun_for(path, bundle, held_names, sources, names=None):
    """``--rerun``: a :class:`~jaxrisk.writers.rerun_log.ChunkLogger` whose ``chain``
    adds its logging to an ``on_chunk`` (the file moved into place when the block ends
    without an error); nothing without ``path``."""
    if not path:
        yield _NoRerun()
        return
    from jaxrisk.writers.rerun_log import ChunkLogger, RerunLog

    with RerunLog(path, bundle, held_names) as rlog:
        yield ChunkLogger(rlog, sources, names)


def cmd_score_recordings(args) -> int:
    """Recordings of any kind, streamed chunk by chunk."""
    from jaxrisk.jobs.stream import check_scorable, score_recordings
    from jaxrisk.writers.atomic import atomic_directory, write_atomic, write_json
    from jaxrisk.writers.names import unique_names
    from jaxrisk.writers.recording_outputs import RecordingOutputs, value_plots
    from jaxrisk.writers.results import recordings_csv, recordings_ranking

    if args.images:
        raise ValueError("--images is for rgb batch files; for recordings use --pictures")
    check_output_set(args.out, "values.csv", "score")
    sources, positions = open_sources(args)
    _describe(sources)
    missing = [n for n in args.ply if not any(n in s.numbers for s in sources)]
    if missing:
        ranges = ", ".join(f"{s.name}: {s.numbers[0]}…{s.numbers[-1]}" for s in sources)
        raise ValueError(f"--ply frames {missing} are in no recording (frame numbers {ranges})")
    inputs = "rgb" if args.backbone else "features"
    images = args.pictures or args.video or bool(args.ply) or bool(args.rerun)
    pictures = args.pictures or args.video or bool(args.ply)
    for s, pos in zip(sources, positions or [None] * len(sources), strict=True):
        check_scorable(s, args.distance, pos, inputs, rgb=pictures)  # before models load
    check_rerun(args)
    if args.backbone:
        rgbd = rgbd_from_args(args, images=images)
    else:
        if args.held_image:
            raise ValueError("--held-image needs --backbone (its features come from the backbone)")
        rgbd = grid_scorer_from_args(args, images=images)
    held = held_from_args(args, rgbd)
    names = tuple(unique_names(list(held.names)))
    height, width = sources[0].size
    from jaxrisk.core.budget import check_frame_memory

    for s in sources:  # a chunk of every recording's frame size, scored at once
        what = f"--chunk {args.chunk} ({s.name})"
        check_frame_memory(what, args.chunk, *s.size, held.m, "a smaller --chunk")
    how = (
        f"rgb {height}×{width} → network {rgbd.input_size(height, width)} → features "
        f"{rgbd.grid_shape(height, width)}"
        if args.backbone
        else "on the recordings' own feature grids"
    )
    log().info(
        f"scoring {_count(len(sources), 'recording')} ({sum(len(s) for s in sources)} frames) × "
        f"{_count(held.m, 'held object')}, {args.chunk} frames per call: {how}",
    )
    start = time.perf_counter()
    with atomic_directory(args.out, marker="values.csv", what="score", option="--out") as tmp:
        outputs = RecordingOutputs(
            tmp,
            sources,
            names,
            rgbd.scorer.bundle,
            pictures=args.pictures,
            every=args.every,
            video=args.video,
            ply=args.ply,
        )
        with rerun_for(args.rerun, rgbd.scorer.bundle, names, sources) as hooks:
            try:
                scores = score_recordings(
                    rgbd,
                    sources,
                    held,
                    chunk=args.chunk,
                    positions=positions,
                    on_chunk=hooks.chain(outputs.on_chunk),
                )
            finally:
                videos = outputs.close()
            hooks.finish(scores)
        write_atomic(os.path.join(tmp, "values.csv"), recordings_csv(scores, names))
        write_json(os.path.join(tmp, "ranking.json"), recordings_ranking(scores, names))
        plots = value_plots(tmp, scores, names)
        scores.timings["write"] = (
            time.perf_counter()
            - start
            - sum(scores.timings[k] for k in ("read", "first call", "score"))
        )
        write_json(os.path.join(tmp, "run.json"), _run_record(sources, names, scores, args))
    _print_summary(scores, names, args, len(videos), len(outputs.written_ply), len(plots))
    return 0


def _print_summary(scores, names, args, videos: int, clouds: int, plots: int) -> None:
    print("held object       | safest recording (risk)      | riskiest recording (risk)")
    for k, name in enumerate(names):
        best, worst = scores.ranking[0, k], scores.ranking[-1, k]
        risk = scores.trajectory_values[:, k]
        print(
            f"{name[:17]:17} | {scores.names[best][:20]:20} ({risk[best]:.3f})      "
            f" | {scores.names[worst][:20]:20} ({risk[worst]:.3f})"
        )
    tm = scores.timings
    rate = tm["frames"] / max(tm["score"] + tm["first call"], 1e-9)
    extra = [f"{n} {what}" for n, what in ((plots, "plots"), (videos, "videos"), (clouds, "PLY"))]
    print(
        f"{tm['frames']} frames: read {tm['read']:.2f} s, first call {tm['first call']:.2f} s "
        f"(compiles), score {tm['score']:.2f} s ({rate:.1f} frames/s overall), write "
        f"{tm['write']:.2f} s; wrote values.csv, ranking.json, run.json, {', '.join(extra)}"
        f"{', frames/' if args.pictures else ''} to {args.out}"
    )

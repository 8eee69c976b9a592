"""``jaxrisk score`` on recordings of any kind: opened lazily, streamed in chunks."""

import os
import sys

from jaxrisk.cli.models import held_from_args, rgbd_from_args


def cmd_score_recordings(args) -> int:
    """Recordings of any kind, streamed chunk by chunk."""
    from jaxrisk.io.atomic import write_atomic, write_json
    from jaxrisk.io.inputs import read_trajectory
    from jaxrisk.io.outputs import recordings_csv, recordings_ranking
    from jaxrisk.io.sources import open_recording
    from jaxrisk.io.streaming import check_scorable, score_recordings, unique_names

    if args.images:
        raise ValueError("--images is for rgb batch files; recordings write values only")
    if args.held_trajectory and len(args.held_trajectory) != len(args.input):
        raise ValueError(
            f"give one --held-trajectory per --input ({len(args.input)} inputs, "
            f"{len(args.held_trajectory)} trajectories)"
        )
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
    sources = [open_recording(p, **options) for p in args.input]
    for s in sources:
        print(s.describe(), file=sys.stderr)
        for line in s.dropped[:5]:
            print(f"  dropped: {line}", file=sys.stderr)
        if len(s.dropped) > 5:
            print(f"  ... and {len(s.dropped) - 5} more dropped", file=sys.stderr)
    positions = None
    if args.held_trajectory:
        positions = [
            read_trajectory(f, s) for f, s in zip(args.held_trajectory, sources, strict=True)
        ]
    for s, pos in zip(sources, positions or [None] * len(sources), strict=True):
        check_scorable(s, args.distance, pos)  # before the backbone loads
    rgbd = rgbd_from_args(args)
    held = held_from_args(args, rgbd)
    height, width = sources[0].size
    print(
        f"scoring {len(sources)} recordings ({sum(len(s) for s in sources)} frames) × {held.m} "
        f"held objects, {args.chunk} frames per call: rgb {height}×{width} → network "
        f"{rgbd.input_size(height, width)} → features {rgbd.grid_shape(height, width)}",
        file=sys.stderr,
    )
    scores = score_recordings(rgbd, sources, held, chunk=args.chunk, positions=positions)
    names = tuple(unique_names(list(held.names)))
    write_atomic(os.path.join(args.out, "values.csv"), recordings_csv(scores, names))
    write_json(os.path.join(args.out, "ranking.json"), recordings_ranking(scores, names))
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
    print(
        f"{tm['frames']} frames: read {tm['read']:.2f} s, first call {tm['first call']:.2f} s "
        f"(compiles), score {tm['score']:.2f} s ({rate:.1f} frames/s overall); wrote "
        f"values.csv, ranking.json to {args.out}"
    )
    return 0

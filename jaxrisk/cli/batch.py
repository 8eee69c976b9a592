"""``jaxrisk batch``: every recording of a manifest scored into a resumable job folder."""

import os

from jaxrisk.cli.help import positive_int
from jaxrisk.cli.logs import log
from jaxrisk.cli.options import (
    add_model_options,
    add_picture_options,
    add_reading_options,
    check_rerun,
)

EXAMPLES = """examples:
  jaxrisk batch --backbone dino/ --bundle B --manifest recordings.txt --held "solo cup" \\
      --distance depth --out scores/          # rerun the same command to resume
  jaxrisk batch --manifest features.txt --distance depth --out scores/  # own feature grids
  srun -N 4 -n 8 jaxrisk batch --distributed --backbone dino/ --manifest recordings.txt \\
      --held knife --distance depth --out /shared/scores/     # SLURM: docs/jobs.md

manifest: one recording per line (# comments; key=value options after the path:
name, depth, intrinsics, held_trajectory, held_masks, fps, depth_scale).
job folder: recordings/<name>/ (values.csv, record.json, pictures, rerun.rrd), failed/<name>.json,
merged/ (values.csv, trajectories.csv, ranking.json, summary.json), report.html (open it in
a browser: ranking, value curves, riskiest frames, failures, settings, timings).
exit code: 0 when every recording finished, 1 when some failed (see merged/summary.json;
--failed-ok: 0 then too) or were not scored.
"""


def _check_out(out: str) -> None:
    """Refuse early (before models load) a --out that cannot hold the job."""
    from jaxrisk.jobs.folder import MARKER, foreign

    if os.path.exists(out):
        if not os.path.isdir(out):
            raise ValueError(f"--out {out!r} exists and is not a directory")
        if foreign(out) and not os.path.isfile(os.path.join(out, MARKER)):
            raise ValueError(
                f"--out {out!r} is a non-empty directory that is not a jaxrisk batch job (no "
                f"{MARKER}); give a new or empty directory"
            )
        if not os.access(out, os.W_OK | os.X_OK):
            raise PermissionError(f"--out {out!r} is not writable")


def _check_features(args, entries) -> None:
    """Without --backbone every recording must carry its own feature grid: refuse the job
    up front naming the first that does not."""
    from jaxrisk.jobs.inputs import without_features

    if args.held_image:
        raise ValueError("--held-image needs --backbone (its features come from the backbone)")
    entry = without_features(entries)
    if entry is not None:
        raise ValueError(
            f"no --backbone, and recording {entry.name!r} ({entry.path}) carries no feature grid "
            "(a project recording's feature_grid); give --backbone, or only recordings with "
            "features"
        )


def cmd_batch(args) -> int:
    from jaxrisk.cli.distributed import join
    from jaxrisk.cli.models import grid_scorer_from_args, held_from_args, rgbd_from_args
    from jaxrisk.jobs.job import BatchOptions, run_batch
    from jaxrisk.jobs.manifest import read_manifest
    from jaxrisk.jobs.merge import summary_line

    entries = read_manifest(args.manifest)
    _check_out(args.out)
    if not args.backbone:
        _check_features(args, entries)
    processes = join(args)
    check_rerun(args)
    images = args.pictures or args.video or bool(args.ply) or bool(args.rerun)
    args.images = images
    if args.backbone:
        rgbd = rgbd_from_args(args, images=images)
    else:
        rgbd = grid_scorer_from_args(args, images=images)
    held = held_from_args(args, rgbd)
    options = BatchOptions(
        chunk=args.chunk,
        pictures=args.pictures,
        every=args.every,
        video=args.video,
        ply=tuple(args.ply),
        plots=args.plots,
        intrinsics=args.intrinsics,
        fps=args.fps,
        depth_scale=args.depth_scale,
        tolerance=args.tolerance,
        rgb_topic=args.rgb_topic,
        depth_topic=args.depth_topic,
        info_topic=args.info_topic,
        loaders=args.loaders,
        ahead=args.ahead,
        rerun=bool(args.rerun),
    )
    stats = run_batch(
        rgbd,
        held,
        entries,
        args.out,
        options,
        process_index=processes.index,
        process_count=processes.count,
        sync=processes.sync,
        restart=args.restart,
        devices=args.devices,
        rerun=args.rerun,
    )
    own = (f"process {processes.index}/{processes.count}: " if processes.count > 1 else "") + (
        f"scored {len(stats['scored'])}, skipped {len(stats['skipped'])} done earlier, "
        f"{len(stats['failed'])} failed; {stats['frames']} frames in {stats['wall']:.1f} s"
    )
    print(own)
    failed = 0 if args.failed_ok else 1
    if "merged" not in stats:
        return failed if stats["failed"] else 0
    merged = stats["merged"]
    print(summary_line(merged) + f"; merged table in {os.path.join(args.out, 'merged')}")
    if stats.get("report"):
        print(f"report: {stats['report']}")
    if stats.get("rerun"):
        print(f"Rerun recording of every finished recording: {stats['rerun']}")
    for f in merged["failed"][:10]:
        log().warning(f"failed: {f['name']} ({f['stage']}): {f['error']}")
    if len(merged["failed"]) > 10:
        log().warning(f"... and {len(merged['failed']) - 10} more failed")
    for m in merged["missing"][:10]:
        log().warning(f"not scored: {m['name']} (rerun the job to score it)")
    if merged["missing"]:
        return 1
    return failed if merged["failed"] else 0


def add_parser(sub) -> None:
    from jaxrisk.cli.distributed import add_options

    p = sub.add_parser(
        "batch",
        help="score every recording of a manifest into a resumable job folder",
        description="Score every recording listed in --manifest (any kind `jaxrisk score` "
        "reads) into the job folder --out: each recording's outputs land whole in "
        "recordings/<name>/ as it finishes, a recording that fails is reported and the others "
        "go on, a rerun skips finished recordings (after checking their hashes) and redoes "
        "the rest, and one merged table is written at the end. Several processes or hosts "
        "share the manifest through jax.distributed. Without --backbone, every recording "
        "must carry its own feature grid (project recordings with feature_grid).",
        epilog=EXAMPLES,
    )
    p.add_argument("--manifest", required=True, metavar="FILE", help="recordings, one per line")
    p.add_argument("--out", required=True, metavar="DIR", help="the job folder")
    p.add_argument(
        "--restart",
        action="store_true",
        help="discard the results in --out of a job with other settings",
    )
    p.add_argument(
        "--failed-ok",
        action="store_true",
        help="exit 0 even when some recordings failed (they are listed in merged/summary.json)",
    )
    add_model_options(p)
    rec = p.add_argument_group("reading (defaults for every recording; manifest keys win)")
    add_reading_options(rec)
    rec.add_argument(
        "--loaders", type=positive_int, default=1, metavar="N", help="threads decoding ahead"
    )
    rec.add_argument(
        "--ahead", type=positive_int, default=2, metavar="N", help="decoded chunks per recording"
    )
    rec.add_argument(
        "--devices",
        type=positive_int,
        metavar="N",
        help="local devices scoring recordings side by side, one thread each (default: all)",
    )
    out = p.add_argument_group("outputs per recording (values.csv and record.json always)")
    add_picture_options(out)
    out.add_argument("--plots", action="store_true", help="value curves per held object")
    out.add_argument(
        "--rerun",
        metavar="FILE.rrd",
        help="a Rerun recording per recording (recordings/<name>/rerun.rrd) and all of them "
        "merged into FILE.rrd at the end (pip install 'jaxrisk[rerun]'; rerun FILE.rrd)",
    )
    add_options(p)
    p.set_defaults(func=cmd_batch)

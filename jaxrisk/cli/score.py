"""``jaxrisk score``: feature batches, or RGB-D batches and recordings of any kind with a
DINOv3 backbone (recordings streamed in chunks: memory does not grow with their length)."""

import os
import time

import numpy as np

from jaxrisk.cli.help import check_output_set
from jaxrisk.cli.logs import log
from jaxrisk.cli.models import bundle_from_args, config_from_args, held_from_args, rgbd_from_args
from jaxrisk.cli.options import (
    add_model_options,
    add_picture_options,
    add_rerun_option,
    add_source_options,
    check_rerun,
)
from jaxrisk.readers.arrays import NpzArrays

EXAMPLES = """examples:
  jaxrisk score --input batch.npz --out out/                      # features [b,t,h,w,c]
  jaxrisk score --backbone dino/ --bundle B --input scene/ --distance depth --out out/
  jaxrisk score --backbone dino/ --bundle B --input clip.mp4 --depth clip_depth/ \\
      --intrinsics intrinsics.json --held-trajectory cup.csv --out out/
  jaxrisk score --backbone dino/ --bundle B --input bag/ --rgb-topic /zed/rgb \\
      --distance depth --out out/
  jaxrisk score --backbone dino/ --bundle B --input scene/ --out out/ --rerun scene.rrd
  jaxrisk score --bundle B --input 'recs/*.npz' --distance depth --out out/  # own feature grids
"""


def timed_call(scorer, batch: dict, held, inputs: str = "features") -> tuple:
    """Call ``scorer`` on ``batch[inputs]`` (features, or rgb for an RGBDScorer); time it."""
    start = time.perf_counter()
    result = scorer(
        batch[inputs],
        batch["depth"],
        held,
        intrinsics=batch.get("intrinsics"),
        held_position=batch.get("held_position"),
        valid=batch.get("valid"),
    )
    result.trajectory_values.block_until_ready()
    return result, time.perf_counter() - start


def ranking_summary(result, names) -> str:
    traj = np.asarray(result.trajectory_values)
    lines = ["held object       | best rollout (risk) | worst rollout (risk)"]
    for k, name in enumerate(names):
        order = np.asarray(result.ranking)[:, k]
        best, worst = order[0], order[-1]
        lines.append(
            f"{name[:17]:17} | {best:4d} ({traj[best, k]:.3f})     "
            f"| {worst:4d} ({traj[worst, k]:.3f})"
        )
    return "\n".join(lines)


def write_result_set(out: str, result, held_names, bundle) -> list[str]:
    """values.csv, ranking.json (and images.npz) as one output set that replaces ``out``
    whole (a non-empty directory that is not a score output is refused)."""
    from jaxrisk.writers.atomic import atomic_directory
    from jaxrisk.writers.results import write_result

    check_output_set(out, "values.csv", "score")
    with atomic_directory(out, marker="values.csv", what="score", option="--out") as tmp:
        names = [os.path.basename(p) for p in write_result(tmp, result, held_names, bundle)]
    return [os.path.join(out, n) for n in names]


def cmd_score(args) -> int:
    from jaxrisk.readers.datasets import expand_patterns

    args.input = expand_patterns(args.input)  # a pattern's matches decide the input's kind
    if args.backbone:
        return cmd_score_rgbd(args)
    from jaxrisk.core.inputs import held_objects
    from jaxrisk.core.scorer import Scorer

    path = args.input[0]
    if not _feature_batch(args.input):  # recordings: their own feature grids (or an error)
        from jaxrisk.cli.recordings import cmd_score_recordings

        return cmd_score_recordings(args)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no input {path!r}")
    if args.held_image:
        raise ValueError("--held-image needs --backbone")
    check_output_set(args.out, "values.csv", "score")
    check_rerun(args)
    with NpzArrays(path) as f:
        batch = dict(f)
    missing = {"features", "depth"} - set(batch)
    if missing:
        hint = " (an rgb batch or recording needs --backbone)" if "rgb" in batch else ""
        raise ValueError(f"{path!r} lacks arrays {sorted(missing)}{hint}")
    from jaxrisk.readers.observation import metres

    batch["depth"] = metres(batch["depth"], repr(path))  # uint16 mm; float m, plausible
    cfg = config_from_args(args, images=args.images or bool(args.rerun))
    scorer = Scorer(bundle_from_args(args.bundle), cfg)
    held = held_objects(scorer.bundle, names=args.held or ["solo cup"])
    result, seconds = timed_call(scorer, batch, held)
    _rerun_batch(args, result, batch, held.names, scorer.bundle)
    paths = write_result_set(args.out, _asked(args, result), held.names, scorer.bundle)
    print(ranking_summary(result, held.names))
    print(f"scored in {seconds:.2f} s (compilation included); wrote {', '.join(paths)}")
    return 0


def _feature_batch(paths: list[str]) -> bool:
    """One ``.npz`` holding ``features`` (a feature batch), or a missing ``.npz`` (named by
    the batch reader's error); anything else is recordings."""
    if len(paths) != 1 or not paths[0].endswith(".npz"):
        return False
    if not os.path.isfile(paths[0]):
        return True
    with NpzArrays(paths[0]) as f:
        return "features" in f.files or "feature_grid" not in f.files


def _asked(args, result):
    """The result without the images computed only for --rerun (images.npz: --images)."""
    import dataclasses

    return result if args.images else dataclasses.replace(result, images=None)


def _rerun_batch(args, result, batch: dict, held_names, bundle) -> None:
    """``--rerun`` for a batch file: each rollout a recording ``rollout_<i>``."""
    if not args.rerun:
        return
    from jaxrisk.writers.rerun_log import RerunLog, log_result

    with RerunLog(args.rerun, bundle, held_names) as rlog:
        log_result(
            rlog,
            [f"rollout_{i}" for i in range(len(batch["depth"]))],
            result,
            rgb=batch.get("rgb"),
            depth=batch["depth"],
            intrinsics=batch.get("intrinsics"),
            held_position=batch.get("held_position"),
        )


def _rgb_batch(paths: list[str]) -> dict | None:
    """The arrays of a single ``rgb [b, t, H, W, 3]`` batch file, else None."""
    if len(paths) != 1 or not paths[0].endswith(".npz") or not os.path.isfile(paths[0]):
        return None
    with NpzArrays(paths[0]) as f:
        if "rgb" not in f.files or f["rgb"].ndim != 5:
            return None
        batch = dict(f)
    if "depth" not in batch:
        raise ValueError(f"{paths[0]!r} has rgb [b,t,H,W,3] but no depth [b,t,H,W]")
    return batch


def cmd_score_rgbd(args) -> int:
    """RGB-D rollouts → values through a DINOv3 backbone."""
    batch = _rgb_batch(args.input)
    if batch is None:
        from jaxrisk.cli.recordings import cmd_score_recordings

        return cmd_score_recordings(args)
    check_output_set(args.out, "values.csv", "score")
    check_rerun(args)
    rgbd = rgbd_from_args(args, images=args.images or bool(args.rerun))
    held = held_from_args(args, rgbd)
    b, t, height, width = batch["rgb"].shape[:4]
    log().info(
        f"scoring {b} rollouts × {t} frames × {held.m} held objects: rgb {height}×{width} → "
        f"features {rgbd.grid_shape(height, width)}",
    )
    result, seconds = timed_call(rgbd, batch, held, inputs="rgb")
    _rerun_batch(args, result, batch, held.names, rgbd.scorer.bundle)
    paths = write_result_set(args.out, _asked(args, result), held.names, rgbd.scorer.bundle)
    print(ranking_summary(result, held.names))
    print(f"scored in {seconds:.2f} s (compilation included); wrote {', '.join(paths)}")
    return 0


def add_parser(sub) -> None:
    sc = sub.add_parser(
        "score",
        help="score feature batches, or RGB-D recordings and videos with --backbone",
        description="Score a .npz feature batch (features, depth, [intrinsics, held_position, "
        "valid]) or, with --backbone, RGB-D input: one .npz with rgb [b,t,H,W,3] and depth "
        "[b,t,H,W], or recordings of any kind (--input repeated, one rollout each): jaxrisk "
        "recordings, the original authors' folders and extracts, videos, TUM RGB-D folders "
        "and ROS 2 bags. Recordings are streamed --chunk frames at a time. Without --backbone, "
        "recordings that carry their own feature grids (jaxrisk recordings with feature_grid) "
        "are scored on them.",
        epilog=EXAMPLES,
    )
    sc.add_argument(
        "--input",
        action="extend",
        nargs="+",
        required=True,
        metavar="PATH",
        help="feature batch .npz; with --backbone an rgb batch .npz, or recordings: paths, "
        "quoted glob patterns or dataset roots (every recording below, named by its folder; "
        "repeatable)",
    )
    sc.add_argument("--out", required=True, help="output directory")
    sc.add_argument("--images", action="store_true", help="also write images.npz (rgb batches)")
    add_model_options(sc)
    add_source_options(sc, "--input")
    out = sc.add_argument_group("outputs (recordings; values.csv, ranking.json, plots always)")
    add_picture_options(out)
    add_rerun_option(out)
    sc.set_defaults(func=cmd_score)

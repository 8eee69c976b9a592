"""Build the embedded default bundle from the synthetic world, reproducibly.

    jaxrisk build-default --out jaxrisk/data/default_bundle

Simulate recordings → pipeline (trajectories, central objects, distances, CDFs, exact
Bézier fits, feature pairs) → hold out 10 % of category pairs and 20 % of the remaining
trajectories → train a small likelihood → object LUT by k-means over the recordings' own
views of each category → the graded offline risk LUT (the language model's stand-in),
calibrated by the demonstrations with --calibrate-prior → save the bundle with
``train_report.json`` (timings, Spearman ρ, sizes) inside it, replacing the old one only
when the new one is complete.
"""

import argparse
import os

from jaxrisk.cli.help import non_negative_int, positive_int
from jaxrisk.storage.shipped import DEFAULT_RECORDINGS
from jaxrisk.train.targets import TARGETS


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--out",
        default=os.path.join("jaxrisk", "data", "default_bundle"),
        help="bundle directory to write",
    )
    p.add_argument(
        "--recordings",
        type=positive_int,
        default=DEFAULT_RECORDINGS,
        help="synthetic recordings to train on",
    )
    p.add_argument("--seed", type=non_negative_int, default=0, help="world and training seed")
    p.add_argument(
        "--target",
        choices=TARGETS,
        default="closest",
        help="trajectory CDF targets: every frame's distance (the paper's) or the closest "
        "approach (the default's: measured better, docs/training.md, 'Training targets')",
    )

    p.add_argument(
        "--demonstrator",
        choices=("own", "prior"),
        default="own",
        help="whose hazard table the world's demonstrator follows: own (a person's own, "
        "disagreeing with the graded prior the bundle holds) or prior (the graded table)",
    )
    p.add_argument(
        "--calibrate-prior",
        action="store_true",
        help="ship the graded prior calibrated by the demonstrations (measured either way "
        "in train_report.json)",
    )


def run(args: argparse.Namespace) -> int:
    from jaxrisk.train.pipeline import build_default

    report = build_default(
        args.out,
        recordings=args.recordings,
        seed=args.seed,
        target=args.target,
        demonstrator=args.demonstrator,
        calibrate_prior=args.calibrate_prior,
    )
    keys = (
        "trajectory_pairs",
        "training_rows",
        "best_val_mse",
        "spearman_held_out_trajectories",
        "spearman_held_out_pairs",
        "spearman_clearance_held_out_trajectories",
        "ceiling_clearance_held_out_trajectories",
        "spearman_clearance_held_out_pairs",
        "ceiling_clearance_held_out_pairs",
        "seconds_total",
        "bundle_bytes",
    )
    for k in keys:
        print(f"{k:40} {report[k]}")
    return 0


def add_parser(sub) -> None:
    name, text, examples = (
        "build-default", "rebuild the embedded default bundle", (
            "jaxrisk build-default --out jaxrisk/data/default_bundle",
        ),
    )  # fmt: skip
    p = sub.add_parser(name, help=text, description=__doc__.split("\n\n")[0], examples=examples)
    add_arguments(p)
    p.set_defaults(func=run)

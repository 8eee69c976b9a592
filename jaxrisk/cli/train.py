"""Train a bundle on your own recordings, end to end.

    jaxrisk train --recordings rec1.npz recs/rec2/ --out my_bundle \\
        [--ratings ratings.csv] [--epochs 50 --batch-size 4096 --lr 1e-3] \\
        [--checkpoints ckpt/ [--resume]] [--overwrite]

Recordings (``.npz`` files or directories, see ``jaxrisk.readers.recording``) must carry
``object_features`` or ``feature_grid``. Steps: read → trajectories, central objects,
distances, CDFs, exact Bézier fits, feature pairs → split by trajectory (20 % validation)
→ train the likelihood (original architecture at the features' width) → object LUT by
k-means (K = 5) over every seen object feature → risk LUT from ``--ratings`` or the
offline rule-based default → save the bundle (with its training config). Progress bars
throughout, a summary at the end.
"""

import argparse
import time

from jaxrisk.cli.help import positive_int
from jaxrisk.cli.options import add_ratings_options
from jaxrisk.train.targets import TARGETS


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--recordings",
        nargs="+",
        required=True,
        metavar="PATH",
        help="recordings with object_features or feature_grid: .npz files, folders, quoted "
        "glob patterns or a folder of recordings (a dataset root)",
    )
    p.add_argument("--out", required=True, help="bundle directory to write")
    p.add_argument(
        "--ratings", help="risk LUT CSV (object_a, object_b, rating_1_unsafe_5_safe, reason)"
    )
    add_ratings_options(p)
    p.add_argument(
        "--calibrate-prior",
        action="store_true",
        help="update the risk LUT by the demonstrations' closest approaches (the prior "
        "learned from demonstrations; docs/training.md)",
    )
    p.add_argument(
        "--max-distance",
        type=float,
        default=0.5,
        help="D: the largest distance the CDF covers, metres",
    )
    p.add_argument("--heads", type=int, default=8, help="attention heads (must divide c)")
    p.add_argument(
        "--target",
        choices=TARGETS,
        default="frames",
        help="what each trajectory's distance CDF is of: every frame's distance (the "
        "paper's) or its closest approach (docs/training.md: 'Training targets') (default: frames)",
    )
    p.add_argument("--epochs", type=int, default=50, help="passes over the training pairs")
    p.add_argument("--batch-size", type=int, default=4096, help="pairs per optimiser step")
    p.add_argument("--lr", type=float, default=1e-3, help="AdamW peak learning rate (cosine decay)")
    p.add_argument("--checkpoints", help="directory for best/ and last/ training checkpoints")
    p.add_argument("--resume", action="store_true", help="continue from --checkpoints/last")
    p.add_argument("--seed", type=int, default=0, help="initialisation, split and shuffle seed")
    p.add_argument(
        "--ensemble",
        type=positive_int,
        default=1,
        help="networks trained at once as one vmapped program and stored together "
        "(scoring: --risk mean / upper); 1: one network, the paper",
    )
    p.add_argument("--overwrite", action="store_true", help="replace an existing bundle")


def run(args: argparse.Namespace) -> int:
    """Train and save; print a summary. Errors propagate (the CLI prints them)."""
    from jaxrisk.train.fit import TrainConfig
    from jaxrisk.train.pipeline import train_on_recordings

    start = time.perf_counter()
    cfg = TrainConfig(
        epochs=args.epochs, batch_size=args.batch_size, learning_rate=args.lr, seed=args.seed
    )
    from jaxrisk.readers.datasets import expand_inputs

    paths = [path for _, path in expand_inputs(args.recordings, "--recordings")]
    s = train_on_recordings(
        paths,
        args.out,
        ratings=args.ratings,
        ratings_held=args.ratings_held,
        ratings_duplicates=args.ratings_duplicates,
        max_distance=args.max_distance,
        heads=args.heads,
        target=args.target,
        train_cfg=cfg,
        checkpoints=args.checkpoints,
        resume=args.resume,
        overwrite=args.overwrite,
        ensemble=args.ensemble,
        calibrate_prior=args.calibrate_prior,
    )
    best = "-" if s["best_val_mse"] is None else f"{s['best_val_mse']:.4g}"
    print(f"recordings                          {s['recordings']}")
    print(f"(trajectory, central object) pairs  {s['trajectory_pairs']}")
    print(f"training / validation rows          {s['training_rows']} / {s['validation_rows']}")
    print(f"best validation MSE                 {best}")
    print(
        f"categories with centroids           {s['categories_with_centroids']} of {s['categories']}"
    )
    print(f"bundle                              {args.out} ({time.perf_counter() - start:.1f} s)")
    return 0


def add_parser(sub) -> None:
    name, text, examples = (
        "train", "train a bundle on your recordings", (
            "jaxrisk train --recordings recs/*.npz --out my_bundle",
            "jaxrisk train --recordings recs/ --ratings prior/ratings.csv --out B "
            "--checkpoints ckpt/ --resume",
            "jaxrisk train --recordings recs/ --out B5 --ensemble 5",
        ),
    )  # fmt: skip
    p = sub.add_parser(name, help=text, description=__doc__.split("\n\n")[0], examples=examples)
    add_arguments(p)
    p.set_defaults(func=run)

"""Train a bundle on your own recordings, end to end.

    python -m train.run --recordings rec1.npz recs/rec2/ --out my_bundle \\
        [--ratings ratings.csv] [--epochs 50 --batch-size 4096 --lr 1e-3] \\
        [--checkpoints ckpt/ [--resume]]

Recordings (``.npz`` files or directories, see ``jaxrisk.recording``) must carry
``object_features`` or ``feature_grid``. Steps: read → trajectories, central objects,
distances, CDFs, exact Bézier fits, feature pairs → split by trajectory (20 % validation)
→ train the likelihood (original architecture at the features' width) → object LUT by
k-means (K = 5) over every seen object feature → risk LUT from ``--ratings`` or the
offline rule-based default → save the bundle. Progress bars throughout, a summary at the end.
"""

import argparse
import os
import sys
import time

import numpy as np
from tqdm import tqdm

from jaxrisk.bundle import ModelBundle
from jaxrisk.checkpoint import save_bundle
from jaxrisk.hazards import offline_risk_lut
from jaxrisk.likelihood import RiskFieldConfig
from jaxrisk.prior import category_index
from jaxrisk.recording import read_recording
from train import fit
from train.dataset import build_pairs, object_feature, split_by_trajectory
from train.luts import build_object_lut, risk_lut_from_csv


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


def main(argv=None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--recordings", nargs="+", required=True)
    p.add_argument("--out", required=True, help="bundle directory to write")
    p.add_argument(
        "--ratings", help="risk LUT CSV (object_a, object_b, rating_1_unsafe_5_safe, reason)"
    )
    p.add_argument("--max-distance", type=float, default=0.5, help="D in metres")
    p.add_argument("--heads", type=int, default=8)
    p.add_argument("--epochs", type=int, default=50)
    p.add_argument("--batch-size", type=int, default=4096)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--checkpoints", help="directory for best/ and last/ training checkpoints")
    p.add_argument("--resume", action="store_true", help="continue from --checkpoints/last")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--overwrite", action="store_true")
    args = p.parse_args(argv)
    start = time.perf_counter()
    try:
        recs = [read_recording(r) for r in tqdm(args.recordings, desc="read")]
        pairs, records = build_pairs(recs, max_distance=args.max_distance, seed=args.seed)
        train_mask, val_mask = split_by_trajectory(pairs.trajectory, 0.2, args.seed)
        c = pairs.held.shape[1]
        heads = args.heads if c % args.heads == 0 else 1
        model_cfg = RiskFieldConfig(features=c, heads=heads, max_distance=args.max_distance)
        cfg = fit.TrainConfig(
            epochs=args.epochs, batch_size=args.batch_size, learning_rate=args.lr, seed=args.seed
        )
        model, history = fit.train(
            model_cfg,
            cfg,
            pairs.subset(train_mask),
            pairs.subset(val_mask),
            checkpoint_dir=args.checkpoints,
            resume=args.resume,
        )
        if args.ratings:
            names = tuple(sorted({c for r in recs for c in r.categories}))
            risk = risk_lut_from_csv(args.ratings, names)
        else:
            risk = offline_risk_lut()
            names = risk.names
            for cat in sorted({c for r in recs for c in r.categories}):
                category_index(names, cat)  # unknown categories: error with close matches
        views = object_views(recs)
        canonical = {names[category_index(names, k)]: np.stack(v) for k, v in views.items()}
        lut, notes = build_object_lut(canonical, names, k=5, seed=args.seed)
        if args.overwrite and os.path.exists(args.out):
            import shutil

            shutil.rmtree(args.out)
        save_bundle(args.out, ModelBundle(model, lut, risk))
    except (ValueError, FileNotFoundError, FileExistsError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    central = sum(r.ctrl is not None and r.cdf is not None for r in records)
    vals = [h["val_mse"] for h in history if h["val_mse"] is not None]
    seen = len(set(np.asarray(lut.category).tolist()))
    print(f"recordings                          {len(recs)}")
    print(f"(trajectory, central object) pairs  {central}")
    print(f"training / validation rows          {int(train_mask.sum())} / {int(val_mask.sum())}")
    print(f"best validation MSE                 {min(vals, default=float('nan')):.4g}")
    print(f"categories with centroids           {seen} of {len(names)}")
    print(f"bundle                              {args.out} ({time.perf_counter() - start:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

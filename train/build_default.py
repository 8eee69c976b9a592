"""Build the embedded default bundle from the synthetic world, reproducibly.

    python -m train.build_default --out jaxrisk/data/default_bundle

Steps: simulate recordings → pipeline (trajectories, central objects, distances, CDFs,
exact Bézier fits, feature pairs) → hold out 10 % of category pairs and 20 % of the
remaining trajectories → train a small likelihood → object LUT by k-means over synthetic
views of all 338 categories → offline rule-based risk LUT → save the bundle and a
``train_report.json`` (timings, Spearman ρ, sizes) next to it.
"""

import argparse
import json
import os
import shutil
import tempfile
import time

import numpy as np
from tqdm import tqdm

from jaxrisk.bundle import ModelBundle
from jaxrisk.checkpoint import save_bundle
from jaxrisk.likelihood import RiskFieldConfig
from jaxrisk.sim import World, WorldConfig
from train import fit
from train.dataset import SUPPORT, build_pairs, split_by_pairs, split_by_trajectory
from train.evaluate import hazard_spearman
from train.luts import build_object_lut


def default_model(features: int = 64) -> RiskFieldConfig:
    """The default bundle's network: the original layout at synthetic-feature width."""
    return RiskFieldConfig(
        features=features, heads=4, layers=2, projection=32, hidden=64, dropout=0.0
    )


def dir_size(path: str) -> int:
    return sum(os.path.getsize(os.path.join(r, f)) for r, _, fs in os.walk(path) for f in fs)


def build(
    out: str,
    *,
    recordings: int = 600,
    seed: int = 0,
    train_cfg: fit.TrainConfig | None = None,
    progress: bool = True,
    overwrite: bool = True,
) -> dict:
    """Build and save the default bundle to ``out``; return the report."""
    t0 = time.perf_counter()
    world = World(WorldConfig(seed=seed))
    recs = [
        world.recording(i)[0]
        for i in tqdm(range(recordings), desc="simulate", disable=not progress)
    ]
    t_sim = time.perf_counter()
    pairs, records = build_pairs(recs, max_distance=0.5, seed=seed, progress=progress)
    t_pipe = time.perf_counter()
    held_out_pairs = split_by_pairs(pairs.held_category, pairs.scene_category, 0.1, seed)
    rest = pairs.subset(~held_out_pairs)
    tr, va = split_by_trajectory(rest.trajectory, 0.2, seed)
    train_set, val_set = rest.subset(tr), rest.subset(va)
    cfg = train_cfg or fit.synthetic()
    with tempfile.TemporaryDirectory() as ckpt:
        model, history = fit.train(
            default_model(world.cfg.features),
            cfg,
            train_set,
            val_set,
            checkpoint_dir=ckpt,
            progress=progress,
        )
    t_train = time.perf_counter()
    names = world.names
    hazard = lambda a, b: world.hazard[names.index(a), names.index(b)]  # noqa: E731
    rho_traj, n_traj = hazard_spearman(model, val_set, hazard, exclude=SUPPORT)
    rho_pairs, n_pairs = hazard_spearman(
        model, pairs.subset(held_out_pairs), hazard, exclude=SUPPORT
    )
    rng = np.random.default_rng([seed, 1])
    views = {n: world.feature(np.full(16, i), rng) for i, n in enumerate(names)}
    lut, notes = build_object_lut(views, names, k=5, seed=seed)
    bundle = ModelBundle(model, lut, world.risk)
    if overwrite and os.path.exists(out):
        shutil.rmtree(out)
    save_bundle(out, bundle)
    t_end = time.perf_counter()
    report = dict(
        recordings=recordings,
        trajectory_pairs=len(records),
        training_rows=len(train_set),
        validation_rows=len(val_set),
        held_out_pair_rows=int(held_out_pairs.sum()),
        final_val_mse=history[-1]["val_mse"],
        best_val_mse=min(h["val_mse"] for h in history),
        spearman_held_out_trajectories=rho_traj,
        items_held_out_trajectories=n_traj,
        spearman_held_out_pairs=rho_pairs,
        items_held_out_pairs=n_pairs,
        spearman_distance_m=0.15,
        seconds_simulate=t_sim - t0,
        seconds_pipeline=t_pipe - t_sim,
        seconds_train=t_train - t_pipe,
        seconds_total=t_end - t0,
        bundle_bytes=dir_size(out),
        object_lut_notes=notes,
        train_config=cfg.__dict__,
    )
    with open(os.path.join(out, "train_report.json"), "w") as f:
        json.dump(report, f, indent=1)
    return report


def main(argv=None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--out", default=os.path.join("jaxrisk", "data", "default_bundle"))
    p.add_argument("--recordings", type=int, default=600)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    report = build(args.out, recordings=args.recordings, seed=args.seed)
    keys = (
        "trajectory_pairs",
        "training_rows",
        "best_val_mse",
        "spearman_held_out_trajectories",
        "spearman_held_out_pairs",
        "seconds_total",
        "bundle_bytes",
    )
    for k in keys:
        print(f"{k:32} {report[k]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""An ensemble of K likelihood networks trained as one vmapped program: its cost and spread.

Trains K = 1 and K = 5 members on the embedded default's training pairs (the synthetic
world's 1,800 recordings, cached as in ``bench_adapt.py``) with the same settings, and
reports the wall time of each (compilation included), each member's validation MSE, and
the members' spread — the standard deviation over members of the control values,
averaged over the controls — on rows they trained on, on held-out trajectories of the
trained pairs, on the held-out category pairs and on a new object (``thermos mug``: a
cup's hazards, a random feature signature) they never saw.

    python benchmarks/bench_ensemble.py --cache /tmp/adapt        # ~10 min on 2 cores
"""

import argparse
import dataclasses
import os
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
sys.path.insert(0, HERE)

from bench_adapt import NEW, default_pairs, new_object  # noqa: E402
from bench_core import cpu_name  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cache", default=os.path.join(tempfile.gettempdir(), "jaxrisk-adapt"))
    p.add_argument("--members", type=int, default=5)
    p.add_argument("--epochs", type=int, default=30)
    args = p.parse_args()

    import jax

    from jaxrisk.train.dataset import build_pairs
    from jaxrisk.train.ensemble import spread, train_ensemble
    from jaxrisk.train.fit import TrainConfig
    from jaxrisk.train.pipeline import default_model, default_split
    from jaxrisk.train.replay import sample_rows
    from jaxrisk.world.sim import World, WorldConfig

    pairs = default_pairs(args.cache)
    held_out_mask, train_set, val_set = default_split(pairs, 0)
    sets = {
        "training rows (2,048 drawn)": sample_rows(train_set, 2048, 0),
        "held-out trajectories": val_set,
        "held-out category pairs": pairs.subset(held_out_mask),
    }
    world = World(WorldConfig(novel=(NEW,)))
    mug = build_pairs(new_object(world, 300_000, 40), seed=2, progress=False, target="closest")[0]
    sets[f"a new object ({NEW[0]})"] = mug
    cfg = dataclasses.replace(TrainConfig.synthetic(), epochs=args.epochs)
    rows, timing = {}, {}
    for k in (1, args.members):
        jax.clear_caches()
        start = time.perf_counter()
        models, history = train_ensemble(
            default_model(64), cfg, k, train_set, val_set, progress=False
        )
        timing[k] = (time.perf_counter() - start, min(min(h["val_mse"]) for h in history))
        if k > 1:
            rows = {name: spread(models, s) for name, s in sets.items()}
    print(
        f"# likelihood ensemble — {cpu_name()}, {os.cpu_count()} cores, jax {jax.__version__}, "
        f"float32; {len(train_set)} training rows, batch {cfg.batch_size}, {cfg.epochs} epochs"
    )
    for k, (seconds, val) in timing.items():
        print(
            f"K = {k}: {seconds:7.1f} s to train (compilation included), best member val MSE "
            f"{val:.5f}"
        )
    print(f"{'rows':36} {'count':>6} {'spread mean':>12} {'median':>8} {'90th pct':>9}")
    for name, s in rows.items():
        print(
            f"{name:36} {len(s):6d} {s.mean():12.4f} {np.median(s):8.4f} "
            f"{np.percentile(s, 90):9.4f}"
        )


if __name__ == "__main__":
    main()

"""Held-out ρ of the default likelihood against a wider one, on the same pairs of a world.

Simulates the default bundle's recordings of one world (``--seed``, ``--demonstrator``),
splits them as ``build_default`` does and trains the default network and one with twice
the projection and hidden width; prints the held-out Spearman ρ against the
demonstrator's hazard (trajectories, category pairs) and the training time.

    python benchmarks/bench_likelihood_width.py --seed 1        # ~25 min on 2 cores
"""

import argparse
import dataclasses
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from bench_core import cpu_name  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--demonstrator", choices=("own", "prior"), default="own")
    args = p.parse_args()
    from jaxrisk.prior.attributes import SUPPORT
    from jaxrisk.storage.shipped import DEFAULT_RECORDINGS
    from jaxrisk.train import fit
    from jaxrisk.train.dataset import build_pairs
    from jaxrisk.train.hazard_metrics import hazard_spearman
    from jaxrisk.train.pipeline import default_model, default_split
    from jaxrisk.world.demonstrator import recording
    from jaxrisk.world.sim import World, WorldConfig

    world = World(WorldConfig(seed=args.seed), args.demonstrator)
    pairs, _ = build_pairs(
        (recording(world, i)[0] for i in range(DEFAULT_RECORDINGS)),
        max_distance=0.5, seed=args.seed, progress=False, target="closest",
    )  # fmt: skip
    held, train_set, val_set = default_split(pairs, args.seed)
    names = world.names
    hazard = lambda a, b: world.hazard[names.index(a), names.index(b)]  # noqa: E731
    base = default_model(world.cfg.features)
    cfg = dataclasses.replace(fit.TrainConfig.synthetic(), seed=args.seed)
    print(f"{cpu_name()}; world seed {args.seed}, demonstrator {args.demonstrator}")
    print("| network | ρ trajectories | ρ pairs | seconds |\n|---|---|---|---|")
    for name, model_cfg in (
        ("default (projection 32, hidden 64)", base),
        ("wide (projection 64, hidden 128)", dataclasses.replace(base, projection=64, hidden=128)),
    ):
        t0 = time.perf_counter()
        model, _ = fit.train(model_cfg, cfg, train_set, val_set, progress=False)
        traj = hazard_spearman(model, val_set, hazard, exclude=SUPPORT)[0]
        pair = hazard_spearman(model, pairs.subset(held), hazard, exclude=SUPPORT)[0]
        print(f"| {name} | {traj:.3f} | {pair:.3f} | {time.perf_counter() - t0:.0f} |")


if __name__ == "__main__":
    main()

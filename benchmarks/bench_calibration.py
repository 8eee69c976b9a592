"""How close the calibrated prior comes to the demonstrator's own table, per bundle.

Prints one table: for each bundle built in the synthetic world (``jaxrisk build-default
--seed S --out DIR``), the demonstrations it holds (``approaches.csv``), the calibration's
link and kernel width, and the distance of the LLM's table and of the calibrated one from
the demonstrator's own hazard — mean absolute error and Spearman ρ over movable pairs, on
the pairs demonstrated, the pairs never demonstrated and the pairs of the value protocol's
scenes. The demonstrator's table is read here, after the fact, to measure; the
calibration itself never sees it.

    python benchmarks/bench_calibration.py /tmp/own/seed0 /tmp/own/seed1   # seconds
"""

import argparse
import os
import sys

import numpy as np
from scipy.stats import spearmanr

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from bench_core import cpu_name  # noqa: E402


def value_pairs(world, scenes: int) -> np.ndarray:
    """(held, scene) category pairs of the value protocol's first ``scenes`` test scenes."""
    from jaxrisk.evaluate.scenes import value_scene

    return np.array(
        [(s.held, b.category) for s in (value_scene(world, i) for i in range(scenes))
         for b in s.boxes]
    )  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("bundles", nargs="+", help="bundle directories built by build-default")
    p.add_argument("--scenes", type=int, default=150, help="value scenes whose pairs count")
    args = p.parse_args()

    from jaxrisk.evaluate.run import trained_demonstrator, trained_world_seed
    from jaxrisk.prior.calibration import bundle_priors, calibrate_prior, read_approaches
    from jaxrisk.storage.bundles import load_bundle
    from jaxrisk.world.sim import World, WorldConfig

    print(f"CPU: {cpu_name()}")
    head = ("bundle", "world", "approaches / pairs", "effects σ", "n₀",
            "MAE LLM → cal.: demonstrated", "never demonstrated", "value scenes",
            "ρ LLM → cal. (movable)")  # fmt: skip
    print("| " + " | ".join(head) + " |")
    print("|---" * len(head) + "|")
    for path in args.bundles:
        bundle = load_bundle(path)
        seed, who = trained_world_seed(bundle), trained_demonstrator(bundle)
        world = World(WorldConfig(features=bundle.config.features, seed=seed), who)
        llm, _, _ = bundle_priors(bundle, path)
        approaches = read_approaches(path)
        cal = calibrate_prior(llm, approaches, bundle.object_lut)
        truth = 1.0 - world.hazard
        movable = ~world.attributes[:, world._support].astype(bool)
        demonstrated = np.zeros_like(truth, bool)
        for held, scene, *_ in cal.pairs:
            demonstrated[world.names.index(held), world.names.index(scene)] = True
        both = np.outer(movable, movable)
        scenes = np.zeros_like(truth, bool)
        vp = value_pairs(world, args.scenes)
        scenes[vp[:, 0], vp[:, 1]] = True
        cells = []
        for mask in (demonstrated & both, ~demonstrated & both, scenes):
            e0 = np.abs(np.asarray(llm.p_safe) - truth)[mask].mean()
            e1 = np.abs(np.asarray(cal.table.p_safe) - truth)[mask].mean()
            cells.append(f"{e0:.3f} → {e1:.3f}")
        r0 = spearmanr(np.asarray(llm.p_safe)[both], truth[both]).statistic
        r1 = spearmanr(np.asarray(cal.table.p_safe)[both], truth[both]).statistic
        row = (os.path.basename(path.rstrip("/")), f"{seed}, {who}",
               f"{len(approaches)} / {len(cal.pairs)}", f"{cal.effect_sd:g}",
               f"{cal.prior_weight:.2f}", *cells, f"{r0:.3f} → {r1:.3f}")  # fmt: skip
        print("| " + " | ".join(row) + " |", flush=True)


if __name__ == "__main__":
    main()

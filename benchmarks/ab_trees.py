"""Scorer throughput of two checkouts, A/B in alternating child processes.

The host's speed drifts by more than the differences a refactor makes, so this runs the
scorer section of ``bench_core.py`` (512 × 896 frames, 32 × 56 grid, random ``paper()``
weights, 338 × 5 centroids) for checkout A, then B, then A, … in fresh processes and
prints the median frames/s of each with its range and the ratio B / A.

    git worktree add /tmp/base <commit>
    python benchmarks/ab_trees.py /tmp/base . --rounds 3

Each checkout is imported from its own folder (its ``jaxrisk`` and ``benchmarks/``); the
child uses only ``bench_core.paper_bundle``/``scene_batch`` and ``Scorer``, which both
sides have.
"""

import argparse
import json
import os
import subprocess
import sys

import numpy as np

CHILD = r"""
import json, sys
sys.path[:0] = [ROOT + "/benchmarks"]
import jax
import bench_core as bc
from jaxrisk import ScoreConfig, Scorer

bundle = bc.paper_bundle(QUICK)
size, grid = ((64, 112), (4, 7)) if QUICK else ((512, 896), (32, 56))
names = ["solo cup", "knife", "laptop", "mug", "bowl", "scissors"]
out = {}
CASES = [(1, "images", 3, "float32"), (1, "values", 3, "float32"), (6, "values", 2, "float32"),
         (6, "images", 2, "float32"), (1, "values", 3, "bfloat16"), (6, "values", 2, "bfloat16")]
for m, outputs, t, dtype in CASES[:CASE_COUNT]:
    feats, depth, k, pos = bc.scene_batch(bundle, 1, t, grid, size, m)
    scorer = Scorer(bundle, ScoreConfig(outputs=outputs, matmul_dtype=dtype))
    held = held_objects(scorer.bundle, names=names[:m])
    dev = [jax.device_put(x) for x in (feats, depth, pos)]
    call = lambda: jax.block_until_ready(
        scorer(dev[0], dev[1], held, intrinsics=k, held_position=dev[2])
    )
    call()
    out[f"m={m} {outputs} {dtype}"] = t / bc.median_time(call, 3)
print(json.dumps(out))
"""


def main():
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("a", help="checkout A (e.g. a git worktree of the base commit)")
    p.add_argument("b", help="checkout B")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--quick", action="store_true", help="tiny shapes: check the script runs")
    p.add_argument(
        "--all",
        action="store_true",
        help="also m = 6 images and bfloat16 values (m = 1, 6); default: the first three",
    )
    args = p.parse_args()
    roots = {"A": os.path.abspath(args.a), "B": os.path.abspath(args.b)}
    runs = {k: [] for k in roots}
    for r in range(args.rounds):
        for name, root in roots.items():
            code = CHILD.replace("ROOT", repr(root)).replace("QUICK", str(args.quick))
            code = code.replace("CASE_COUNT", str(6 if args.all else 3))
            res = subprocess.run(
                [sys.executable, "-c", code], capture_output=True, text=True, cwd="/", check=False
            )
            if res.returncode:
                sys.exit(f"error: checkout {name} ({root}) failed:\n{res.stderr[-2000:]}")
            runs[name].append(json.loads(res.stdout.strip().splitlines()[-1]))
            print(f"round {r} {name}: {runs[name][-1]}", file=sys.stderr, flush=True)
    print(f"A = {roots['A']}\nB = {roots['B']}\n")
    print("| frames/s | A | B | B / A |\n|---|---|---|---|")
    for key in runs["A"][0]:
        a = [x[key] for x in runs["A"]]
        b = [x[key] for x in runs["B"]]
        print(
            f"| {key} | {np.median(a):.3f} ({min(a):.3f}–{max(a):.3f}) | "
            f"{np.median(b):.3f} ({min(b):.3f}–{max(b):.3f}) | {np.median(b) / np.median(a):.2f} |"
        )


if __name__ == "__main__":
    main()

"""One short check on a GPU (or whatever JAX's default device is): the scorer, the map
ranking, the costmap and MPPI, with the shapes of the CPU benchmarks, one table.

Rows (all float32, compile apart, median of 3 calls):

- scorer: ``paper()`` weights (random), b = 1, t = 8 frames of 512 × 896 (32 × 56 cells),
  m = 1, P75, values only (``bench_pixels.py``'s case);
- cell-level scoring: 16 × 8 varying 224 × 224 frames, network and centroids, grid and
  cells (``bench_cells.py``'s part 1);
- the 512 × 896 cell map: costmap builds at 8, 4, 2 cm, ranking 1,024 × 16 on the map and
  on the costmap, MPPI 256 × 16 × 10 on each (``bench_costmap.py``'s second section).

    bash benchmarks/gpu_check.sh          # on the GPU machine: writes $OUT/gpu.md
    python benchmarks/bench_gpu.py --out gpu.md
"""

import argparse
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from bench_core import paper_bundle, scene_batch  # noqa: E402
from bench_map import timed  # noqa: E402


def device_line() -> str:
    import jax

    d = jax.devices()[0]
    kind = getattr(d, "device_kind", d)
    return f"{d.platform}: {kind} × {jax.device_count()}, jax {jax.__version__}"


def scorer_row(rows, bundle, repeats: int) -> None:
    import jax

    from jaxrisk import ScoreConfig, Scorer, held_objects

    feats, depth, k, pos = scene_batch(bundle, 1, 8, (32, 56), (512, 896), 1)
    scorer = Scorer(bundle, ScoreConfig())
    held = held_objects(scorer.bundle, names=["solo cup"])

    def call():
        out = scorer(feats, depth, held, intrinsics=k, held_position=pos)
        return jax.block_until_ready(out)

    compile_s, secs = timed(call, repeats)
    rows.append(
        (
            "scorer 1×8 512×896, paper(), P75",
            f"{8 / secs:,.1f} frames/s",
            f"compile {compile_s:.1f} s",
            "",
        )
    )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=None, help="also write the table to this file")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    args.quick = False
    start = time.perf_counter()
    import bench_cells
    import bench_costmap
    from bench_plan import rollout_scenes

    from jaxrisk import ScoreConfig

    rows = []
    bundle = paper_bundle(False)
    scorer_row(rows, bundle, args.repeats)
    feats, depth, k, pos = rollout_scenes(bundle, 16, 8, (14, 14), (224, 224))
    pos = pos + np.random.default_rng(1).normal(scale=0.1, size=pos.shape).astype(np.float32)
    base = ScoreConfig(frames_per_chunk=8)
    bench_cells.compare(args, rows, bundle, "224×224 paper()", feats, depth, None, pos, k, base)
    rmap, s, g = bench_costmap.paper_map(False)
    bench_costmap.section("512×896 cell map, paper() random (P75)", rmap, s, g, args, rows)
    lines = [f"# jaxrisk on {device_line()} ({time.perf_counter() - start:.0f} s)", ""]
    lines += ["| case | rate / time | compile | notes |", "|---|---|---|---|"]
    cell = lambda x: str(x).strip().replace("|", "\\|")  # noqa: E731
    lines += ["| " + " | ".join(cell(x) for x in row) + " |" for row in rows]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as f:
            f.write(text)


if __name__ == "__main__":
    main()

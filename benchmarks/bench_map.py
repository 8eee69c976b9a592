"""The risk map as a planner's value function: build once, rank thousands of rollouts.

One 512 × 896 frame (32 × 56 feature grid), ``paper()`` weights (random), m = 1, float32,
the paper's P75 frame value and mean over steps. Prints one table:

- map build time per point set (every pixel, per feature cell, 1 cm voxels), compile apart;
- ranking N × T candidate rollouts (default 1,024 × 16) per point set, against the
  per-frame ``Scorer`` path on the same candidates (each step a frame of the static scene:
  a subset is timed and extrapolated, and the table says so); the every-pixel map is timed
  on a subset too;
- errors of the cell and voxel maps' frame values against the every-pixel map's;
- memory of an m = 6 map, bytes per point.

    python benchmarks/bench_map.py            # full run (~5 min on 2 cores)
    python benchmarks/bench_map.py --quick    # small shapes, a smoke run of the script
"""

import argparse
import dataclasses
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from bench_core import cpu_name, median_time, paper_bundle, scene_batch  # noqa: E402


def candidates(n: int, t: int, m: int, seed: int = 0) -> np.ndarray:
    """Smooth random rollouts in front of the camera: ``[n, t, m, 3]`` (camera frame)."""
    rng = np.random.default_rng(seed)
    start = rng.uniform([-0.4, -0.2, 0.5], [0.4, 0.3, 1.2], size=(n, 1, m, 3))
    steps = rng.normal(scale=0.02, size=(n, t, m, 3)).cumsum(axis=1)
    return (start + steps).astype(np.float32)


def timed(fn, repeats: int) -> tuple[float, float]:
    """(first call incl. compilation − a warm call, median warm call) in seconds."""
    start = time.perf_counter()
    fn()
    first = time.perf_counter() - start
    warm = median_time(fn, repeats)
    return max(first - warm, 0.0), warm


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small shapes (smoke run)")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    import jax
    import jax.numpy as jnp

    from jaxrisk import (
        PointSet,
        ScoreConfig,
        Scorer,
        build_risk_map,
        held_objects,
        map_trajectory_values,
    )
    from jaxrisk.maps.build import _build
    from jaxrisk.maps.riskmap import Observation, compact

    bundle = paper_bundle(args.quick)
    size, grid = ((64, 112), (4, 7)) if args.quick else ((512, 896), (32, 56))
    n, t = (64, 4) if args.quick else (1024, 16)
    feats, depth, k, _ = scene_batch(bundle, 1, 1, grid, size, 1)
    config = ScoreConfig()
    scorer = Scorer(bundle, config)
    held = held_objects(scorer.bundle, names=["solo cup"])
    x = candidates(n, t, 1)
    rows = []

    sets = {
        "pixels": PointSet("pixels"),
        "cells": PointSet("cells"),
        "1 cm voxels": PointSet("voxels"),
    }
    maps = {}
    obs = Observation(jnp.asarray(feats[0]), jnp.asarray(depth[0]), jnp.asarray(k))
    for name, points in sets.items():

        def build(points=points):
            return jax.block_until_ready(_build(bundle, obs, held, config, points))

        compile_s, build_s = timed(build, args.repeats)
        maps[name] = compact(build())
        rows.append(
            (
                f"build: {name}",
                f"{build_s * 1e3:.0f} ms",
                f"compile {compile_s:.1f} s",
                f"P = {maps[name].size:,} points",
            )
        )

    rank = jax.jit(map_trajectory_values)
    results, per_call = {}, {}
    for name, rmap in maps.items():
        sub = n if rmap.size < 50_000 else max(1, n // 128)  # every pixel: a subset
        xs = jnp.asarray(x[:sub])
        compile_s, secs = timed(
            lambda rmap=rmap, xs=xs: jax.block_until_ready(rank(rmap, xs)), args.repeats
        )
        per_call[name] = secs * n / sub
        note = "" if sub == n else f" (timed {sub}×{t}, extrapolated)"
        rows.append(
            (
                f"rank {n}×{t}: {name} map",
                f"{per_call[name] * 1e3:.1f} ms{note}",
                f"compile {compile_s:.1f} s",
                f"{n * t / per_call[name]:,.0f} steps/s",
            )
        )
        results[name] = np.asarray(
            map_trajectory_values(rmap, jnp.asarray(x[: max(sub, 8)])).frame_values
        )

    # the per-frame path: every step of every candidate is a frame of the same static scene
    frames = 2 if args.quick else 4
    f = np.broadcast_to(feats[:, :1], (1, frames, *feats.shape[2:]))
    d = np.broadcast_to(depth[:, :1], (1, frames, *depth.shape[2:]))
    pos = x[:1, :frames]

    def per_frame():
        jax.block_until_ready(scorer(f, d, held, intrinsics=k, held_position=pos))

    compile_s, secs = timed(per_frame, max(1, args.repeats - 1))
    scorer_call = secs / frames * n * t
    rows.append(
        (
            f"rank {n}×{t}: per-frame Scorer",
            f"{scorer_call:.1f} s (timed {frames} frames, extrapolated)",
            f"compile {compile_s:.1f} s",
            f"{frames / secs:.2f} frames/s",
        )
    )
    ratio = scorer_call / per_call["cells"]

    exact = results["pixels"]
    for name in ("cells", "1 cm voxels"):
        err = np.abs(results[name][: len(exact)] - exact)
        rows.append(
            (
                f"error of {name} vs pixels",
                f"max {err.max():.4f}",
                f"mean {err.mean():.4f}",
                f"over {err.size} frame values",
            )
        )

    six = build_risk_map(
        bundle,
        feats[0],
        depth[0],
        held_objects(bundle, ["solo cup", "knife", "laptop", "mug", "bowl", "scissors"]),
        intrinsics=k,
        points=PointSet("cells"),
    )
    nbytes = sum(leaf.nbytes for leaf in jax.tree_util.tree_leaves(six))
    rows.append(
        (
            "memory, m = 6 map",
            f"{nbytes / six.size:.0f} bytes/point",
            f"{nbytes / 2**20:.2f} MiB (cells)",
            f"P = {six.size:,}",
        )
    )

    cell_ms = per_call["cells"] * 1e3
    print(f"# risk map benchmark — {cpu_name()}, {os.cpu_count()} cores, jax {jax.__version__}")
    print(
        f"# {size[0]}×{size[1]} frame, {grid[0]}×{grid[1]} grid, "
        f"{'tiny' if args.quick else 'paper()'} weights, m = 1, float32, "
        f"{type(config.frame_stat).__name__}({config.frame_stat.q}), TrajectoryMean"
    )
    print("| what | time | | |\n|---|---|---|---|")
    for row in rows:
        print("| " + " | ".join(row) + " |")
    met = lambda ok: "met" if ok else "NOT met"  # noqa: E731
    print(
        f"\ntarget: cell-level ranking of {n}×{t} ≤ 100 ms: {cell_ms:.0f} ms — "
        f"{met(cell_ms <= 100)}"
    )
    print(f"target: ≥ 1,000× the per-frame path's throughput: {ratio:,.0f}× — {met(ratio >= 1000)}")
    mean = dataclasses.replace(config, frame_stat=__import__("jaxrisk").FrameMean())
    cells = maps["cells"].with_config(mean)
    _, secs = timed(lambda: jax.block_until_ready(rank(cells, jnp.asarray(x))), args.repeats)
    print(f"(for scale: the same cell-level ranking with FrameMean: {secs * 1e3:.0f} ms)")


if __name__ == "__main__":
    main()

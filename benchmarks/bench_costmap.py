"""The risk costmap against the exact map: build time, interpolation error, ranking, MPPI.

Two maps, m = 1, float32, the maps' own frame statistic (P75 unless said):

- the demo's: its table scene (192 × 256 frame, 12 × 16 cells), the embedded default
  bundle, the demo's P99 frame value and its carry plane;
- part 1 of ``bench_plan.py``: one 512 × 896 frame (32 × 56 cells, P = 1,792),
  ``paper()`` weights (random), the paper's P75.

For each: the costmap's build at 2, 4 and 8 cm over the map's bounds (points ± D;
compile apart), every node exact and coarse-to-fine (the default, 2 levels);
|costmap − exact map| frame value at 4,096 random positions in the bounds (p50, p99,
max); ranking 1,024 × 16 candidate rollouts on each (and the rankings' agreement); MPPI
256 × 16 × 10 on each, the plans scored on the exact map.

    python benchmarks/bench_costmap.py           # ~3 min on 2 cores
    python benchmarks/bench_costmap.py --quick   # small shapes, a smoke run of the script
"""

import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from bench_core import cpu_name, paper_bundle, quick_args  # noqa: E402
from bench_map import timed  # noqa: E402


def demo_map():
    """The demo's cell map (P99, m = 1), its start and goal in the carry plane."""
    from jaxrisk import FrameQuantile, ScoreConfig, build_risk_map, held_objects
    from jaxrisk.storage.shipped import default_bundle
    from jaxrisk.world import demo
    from jaxrisk.world.demo_plan import scene_observation
    from jaxrisk.world.sim import World, WorldConfig

    bundle = default_bundle()
    cfg = WorldConfig(height=192, width=256, focal=220.0, stride=16, features=64, seed=0)
    world = World(cfg)
    obs = scene_observation(world, demo.table_scene(world), np.random.default_rng(0))
    config = ScoreConfig(frame_stat=FrameQuantile(demo.QUANTILE))
    rmap = build_risk_map(
        bundle, obs["features"], obs["depth"], held_objects(bundle, names=[demo.HELD]),
        intrinsics=obs["intrinsics"],
        config=config,
    )  # fmt: skip
    z = demo.carry_z(world)
    return rmap, np.array([*demo.START, z]), np.array([*demo.GOAL, z])


def paper_map(quick: bool):
    from bench_plan import part1_map

    class A:
        pass

    args = A()
    args.quick = quick
    return part1_map(args, paper_bundle(quick))


def candidates(rmap, n: int, t: int, seed: int = 0) -> np.ndarray:
    """Smooth random rollouts inside the map's bounds: ``[n, t, 1, 3]``."""
    from jaxrisk.plan.costs import map_bounds

    lo, hi = map_bounds(rmap)
    rng = np.random.default_rng(seed)
    start = rng.uniform(lo, hi, size=(n, 1, 1, 3))
    steps = rng.normal(scale=0.02, size=(n, t, 1, 3)).cumsum(axis=1)
    return np.clip(start + steps, lo, hi).astype(np.float32)


def section(name, rmap, start, goal, args, rows):
    import jax
    import jax.numpy as jnp
    from scipy.stats import spearmanr

    from jaxrisk import build_costmap, costmap_trajectory_values, map_trajectory_values
    from jaxrisk.maps.costmap import costmap_frame_values
    from jaxrisk.maps.query import map_frame_values
    from jaxrisk.plan import MPPI, plan_path
    from jaxrisk.plan.costs import map_bounds

    lo, hi = map_bounds(rmap)
    rng = np.random.default_rng(1)
    probe = rng.uniform(lo, hi, size=(256 if args.quick else 4096, 1, 3)).astype(np.float32)
    exact_probe = np.asarray(jax.jit(map_frame_values)(rmap, probe).values)[:, 0]
    box = " × ".join(f"{h - lo_:.2f}" for lo_, h in zip(lo, hi, strict=True))
    rows.append((name, f"P = {rmap.size:,} points", f"bounds {box} m", ""))
    cmaps = {}
    for res, levels in [(r, lv) for r in (0.08, 0.04, 0.02) for lv in (0, 2)]:

        def build(res=res, levels=levels):
            return jax.block_until_ready(build_costmap(rmap, res, levels=levels))

        compile_s, secs = timed(build, 1)
        cmap = build()
        cmaps[res, levels] = cmap
        got = np.asarray(jax.jit(costmap_frame_values)(cmap, probe).values)[:, 0]
        err = np.abs(got - exact_probe)
        how = "every node" if levels == 0 else f"{levels} levels"
        rows.append(
            (
                f"  costmap {res * 100:.0f} cm build, {how}",
                f"{secs:.2f} s",
                f"compile {compile_s:.1f} s, {np.prod(cmap.shape):,} nodes",
                f"|err| p50 {np.percentile(err, 50):.4f} p99 {np.percentile(err, 99):.4f} "
                f"max {err.max():.4f}",
            )
        )
    cmap = cmaps[0.04, 2]
    n, t = (64, 16) if args.quick else (1024, 16)
    trajs = jnp.asarray(candidates(rmap, n, t))
    exact = jax.jit(lambda x: map_trajectory_values(rmap, x).trajectory_values)
    fast = jax.jit(lambda x: costmap_trajectory_values(cmap, x).trajectory_values)
    for label, fn in (("exact map", exact), ("costmap 4 cm", fast)):
        compile_s, secs = timed(lambda fn=fn: jax.block_until_ready(fn(trajs)), args.repeats)
        rows.append(
            (f"  rank {n} × {t}: {label}", f"{secs * 1e3:.1f} ms", f"compile {compile_s:.1f} s", "")
        )
    a, b = np.asarray(exact(trajs))[:, 0], np.asarray(fast(trajs))[:, 0]
    top = len(set(np.argsort(a)[:10]) & set(np.argsort(b)[:10]))
    rows.append(
        (
            "  costmap vs exact ranking",
            f"ρ {spearmanr(a, b)[0]:.3f}",
            f"top-10 overlap {top}/10",
            f"|value err| max {np.abs(a - b).max():.4f}",
        )
    )
    samples, iterations = (32, 3) if args.quick else (256, 10)
    planner = MPPI(samples=samples, iterations=iterations)
    line_value = jax.jit(lambda x: map_trajectory_values(rmap, x[None, :, None]).trajectory_values)
    for label, target in (("exact map", rmap), ("costmap 4 cm", cmap)):

        def run(target=target):
            return jax.block_until_ready(
                plan_path(target, start, goal, planner=planner, horizon=16)
            )

        compile_s, secs = timed(run, args.repeats)
        out = run()
        risk = float(line_value(out.states)[0, 0])
        miss = float(np.linalg.norm(np.asarray(out.states[-1]) - goal))
        rows.append(
            (
                f"  MPPI {samples}×16×{iterations}: {label}",
                f"{secs * 1e3:.0f} ms",
                f"compile {compile_s:.1f} s",
                f"exact-map risk {risk:.4f}, goal miss {miss * 100:.1f} cm",
            )
        )


def main():
    args = quick_args(__doc__)
    import jax

    rows = []
    section("demo map (P99)", *demo_map(), args, rows)
    section("512×896 cell map, paper() random (P75)", *paper_map(args.quick), args, rows)
    print(
        f"\n# risk costmap — {cpu_name()}, {os.cpu_count()} cores, jax {jax.__version__}, float32"
    )
    for r in rows:
        print(f"{r[0]:44} {r[1]:>14}  {r[2]:34} {r[3]}")


if __name__ == "__main__":
    start = time.perf_counter()
    main()
    print(f"# {time.perf_counter() - start:.0f} s")

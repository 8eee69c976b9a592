"""Planners on the risk map, and the fast (centroid) likelihood for world-model rollouts.

Part 1 — one 512 × 896 frame (32 × 56 feature grid), ``paper()`` weights (random), m = 1,
float32, its cell map (one point per feature cell), the paper's P75 frame value and mean
over steps: MPPI, CEM and the gradient planner at 256 samples × 16 steps × 10 iterations
(the gradient planner: 4 restarts × 100 Adam steps), a start and goal on either side of
the scene. Compile is timed apart; each plan's cost, risk and goal error against the
straight line.

Part 2 — world-model rollouts: 64 rollouts × 8 frames of *varying* features (each frame a
new scene; with ``paper()`` random weights at 128 × 224, and with the embedded trained
bundle on the synthetic world at 96 × 128, P99 frame value), scored by the network and by
the centroid likelihood
(``ScoreConfig(likelihood="centroids")``: the network once per (held object, centroid)
pair, cells take their nearest centroid's curve, or a soft top-k mixture): frames/s, the
error of frame values and the agreement of the rankings; the network with bfloat16
matmuls is one more mode there.

Part 1b — the corridor planner (the paper's: a smooth curve outside the α-balls) beside
the three on the demo's map and on part 1's map: time, length, jerk, continuous clearance
and map risk (``benchmarks/bench_corridor.py``; ``--only corridor``).

Part 3 — precision for planners: the cell map of part 1 built with float32 and with
bfloat16 matmuls (``ScoreConfig(matmul_dtype=...)``): build time, the values of 1,024 × 16
candidate rollouts on each, their ranking agreement, and MPPI's plan on each map scored on
the float32 map.

    python benchmarks/bench_plan.py            # full run (~5 min on 2 cores)
    python benchmarks/bench_plan.py --quick    # small shapes, a smoke run of the script
"""

import argparse
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from bench_core import cpu_name, paper_bundle, scene_batch  # noqa: E402
from bench_map import timed  # noqa: E402


def planners(quick: bool) -> dict:
    from jaxrisk.plan import CEM, MPPI, GradientPlanner

    n, it = (32, 3) if quick else (256, 10)
    return {
        "MPPI": MPPI(samples=n, iterations=it),
        "CEM": CEM(samples=n, iterations=it, elites=max(2, n // 16)),
        "gradient (4 × 100 Adam)": GradientPlanner(steps=10 if quick else 100, restarts=4),
    }


def part1_map(args, bundle):
    """Part 1's cell map, start and goal (also the corridor section's second map)."""
    from jaxrisk import build_risk_map, held_objects

    size, grid = ((64, 112), (4, 7)) if args.quick else ((512, 896), (32, 56))
    feats, depth, k, _ = scene_batch(bundle, 1, 1, grid, size, 1)
    rmap = build_risk_map(
        bundle, feats[0, 0], depth[0, 0], held_objects(bundle, ["solo cup"]), intrinsics=k
    )
    return rmap, np.array([-0.35, 0.0, 0.6]), np.array([0.35, 0.05, 0.6])


def section_planners(args, bundle, rows) -> None:
    import jax
    import jax.numpy as jnp

    from jaxrisk import FrameMean, ScoreConfig, map_trajectory_values
    from jaxrisk.core.values import FrameSmoothQuantile
    from jaxrisk.plan import MPPI, GradientPlanner, plan_path, straight_line

    size = (64, 112) if args.quick else (512, 896)
    rmap, start, goal = part1_map(args, bundle)
    horizon = 16
    line = straight_line(jnp.asarray(start, jnp.float32), jnp.asarray(goal, jnp.float32), horizon)
    value = jax.jit(lambda x: map_trajectory_values(rmap, x[None, :, None]).trajectory_values)
    line_risk = float(value(line)[0, 0])
    rows.append(("cell map", f"P = {rmap.size:,} points", f"{size[0]}×{size[1]} frame", ""))
    rows.append(("straight line", f"P75 risk {line_risk:.3f}", "", ""))
    n, it = (32, 3) if args.quick else (256, 10)
    runs = [(f"{name}, P75 map", planner, rmap) for name, planner in planners(args.quick).items()]
    runs += [
        (
            "MPPI, FrameMean map",
            MPPI(samples=n, iterations=it),
            rmap.with_config(ScoreConfig(frame_stat=FrameMean())),
        ),
        (
            "gradient, smooth P75 map",
            GradientPlanner(steps=10 if args.quick else 100),
            rmap.with_config(ScoreConfig(frame_stat=FrameSmoothQuantile(0.75, 0.01))),
        ),
    ]
    for name, planner, m in runs:

        def run(planner=planner, m=m):
            out = plan_path(m, start, goal, planner=planner, horizon=horizon)
            return jax.block_until_ready(out)

        compile_s, secs = timed(run, args.repeats)
        out = run()
        risk = float(value(out.states)[0, 0])  # always the P75 value, for comparison
        miss = float(np.linalg.norm(np.asarray(out.states[-1]) - goal))
        rows.append(
            (
                f"plan: {name}",
                f"{secs * 1e3:.0f} ms",
                f"compile {compile_s:.1f} s",
                f"P75 risk {risk:.3f}, goal miss {miss * 100:.1f} cm, cost {float(out.cost):.3f}",
            )
        )


def rollout_scenes(bundle, n: int, t: int, grid, size, seed: int = 0):
    """``n`` rollouts × ``t`` frames, each frame its own scene (a world model's prediction)."""
    feats, depth, k, pos = [], [], None, []
    for i in range(n):
        f, d, k, p = scene_batch(bundle, 1, t, grid, size, 1, seed=seed + i)
        feats.append(f[0]), depth.append(d[0]), pos.append(p[0])
    return np.stack(feats), np.stack(depth), k, np.stack(pos)


def world_rollouts(n: int, t: int, seed: int = 0):
    """``n`` rollouts × ``t`` frames of the synthetic world (a new random scene per rollout,
    the held cup carried across it), for the embedded *trained* bundle."""
    from jaxrisk.world.sim import Box, World, WorldConfig

    world = World(WorldConfig())
    rng = np.random.default_rng(seed)
    cup = world.names.index("solo cup")
    feats, depth, valid, pos = [], [], [], []
    for _ in range(n):
        scene = world.scene(rng)
        a, b = rng.uniform(-0.35, 0.35, size=(2, 2))
        f_, d_, v_, p_ = [], [], [], []
        for s in np.linspace(0, 1, t):
            box = Box(cup, a + s * (b - a), np.array([0.07, 0.07, 0.1]), lift=0.12)
            boxes = [*scene, box]
            d, m = world.render(boxes, rng)
            _, g = world.frame_features(boxes, m, rng)
            f_.append(g), d_.append(d), v_.append(m != len(boxes))
            p_.append([[*box.center, box.top(world.cfg.camera_height)]])
        feats.append(f_), depth.append(d_), valid.append(v_), pos.append(p_)
    arrays = (np.array(feats), np.array(depth), np.array(valid), np.array(pos, np.float32))
    return (*arrays, world.cfg.intrinsics)


def section_fast(args, bundle, rows) -> None:
    from jaxrisk import FrameQuantile, ScoreConfig
    from jaxrisk.storage.shipped import default_bundle

    n, t = (8, 2) if args.quick else (64, 8)
    size, grid = ((64, 112), (4, 7)) if args.quick else ((128, 224), (8, 14))
    feats, depth, k, pos = rollout_scenes(bundle, n, t, grid, size)
    pos = pos + np.random.default_rng(1).normal(scale=0.1, size=pos.shape).astype(np.float32)
    _compare_likelihoods(
        args,
        rows,
        bundle,
        "paper() random",
        feats,
        depth,
        None,
        pos,
        k,
        ScoreConfig(frames_per_chunk=8),
    )
    feats, depth, valid, pos, k = world_rollouts(n, t)
    _compare_likelihoods(
        args,
        rows,
        default_bundle(),
        "embedded trained",
        feats,
        depth,
        valid,
        pos,
        k,
        ScoreConfig(frames_per_chunk=8, frame_stat=FrameQuantile(0.99)),
    )


def _compare_likelihoods(args, rows, bundle, label, feats, depth, valid, pos, k, base) -> None:
    import dataclasses

    import jax

    from jaxrisk import Scorer, held_objects

    n, t = feats.shape[:2]
    modes = {
        "network": base,
        "centroids, nearest": dataclasses.replace(base, likelihood="centroids"),
        "centroids, top-5 mixture": dataclasses.replace(
            base, likelihood="centroids", likelihood_top_k=5
        ),
        "network, bfloat16": dataclasses.replace(base, matmul_dtype="bfloat16"),
    }
    results = {}
    for name, config in modes.items():
        scorer = Scorer(bundle, config)
        held = held_objects(scorer.bundle, names=["solo cup"])

        def call(scorer=scorer, held=held):
            return jax.block_until_ready(
                scorer(feats, depth, held, intrinsics=k, held_position=pos, valid=valid)
            )

        compile_s, secs = timed(call, args.repeats)
        results[name] = call()
        note = ""
        if name != "network":
            ref, got = results["network"], results[name]
            err = np.abs(np.asarray(got.frame_values) - np.asarray(ref.frame_values))
            agree = _rank_agreement(
                np.asarray(ref.trajectory_values[:, 0]), np.asarray(got.trajectory_values[:, 0])
            )
            note = f"frame value error max {err.max():.3f} mean {err.mean():.4f}; {agree}"
        rows.append(
            (
                f"{n}×{t} varying frames, {label}: {name}",
                f"{n * t / secs:,.0f} frames/s",
                f"compile {compile_s:.1f} s",
                note,
            )
        )


def section_precision(args, bundle, rows) -> None:
    """The cell map built with float32 and with bfloat16 matmuls: build time, the values
    of N × 16 candidate rollouts, their ranking, and MPPI's plan on each map."""
    import dataclasses

    import jax
    import jax.numpy as jnp
    from bench_map import candidates

    from jaxrisk import ScoreConfig, build_risk_map, held_objects, map_trajectory_values
    from jaxrisk.plan import MPPI, plan_path

    size, grid = ((64, 112), (4, 7)) if args.quick else ((512, 896), (32, 56))
    feats, depth, k, _ = scene_batch(bundle, 1, 1, grid, size, 1)
    n = 64 if args.quick else 1024
    traj = jnp.asarray(candidates(n, 16, 1))
    start, goal = np.array([-0.35, 0.0, 0.6]), np.array([0.35, 0.05, 0.6])
    maps, values = {}, {}
    for dtype in ("float32", "bfloat16"):
        config = dataclasses.replace(ScoreConfig(), matmul_dtype=dtype)

        def build(config=config):
            m = build_risk_map(
                bundle,
                feats[0, 0],
                depth[0, 0],
                held_objects(bundle, ["solo cup"]),
                intrinsics=k,
                config=config,
            )
            return jax.block_until_ready(m)

        compile_s, secs = timed(build, args.repeats)
        maps[dtype] = build()
        values[dtype] = np.asarray(map_trajectory_values(maps[dtype], traj).trajectory_values)[:, 0]
        rows.append(
            (f"cell map, {dtype} matmuls", f"build {secs:.2f} s", f"compile {compile_s:.1f} s", "")
        )
    err = np.abs(values["bfloat16"] - values["float32"])
    rows.append(
        (
            f"{n} × 16 candidates on the bfloat16 map vs the float32 map",
            "",
            "",
            f"value error max {err.max():.4f} mean {err.mean():.5f}; "
            + _rank_agreement(values["float32"], values["bfloat16"])
            + f"; top-10 overlap {_top_overlap(values['float32'], values['bfloat16'], 10)}/10",
        )
    )
    planner = MPPI(samples=32 if args.quick else 256, iterations=3 if args.quick else 10)
    value = jax.jit(
        lambda x: map_trajectory_values(maps["float32"], x[None, :, None]).trajectory_values
    )
    for dtype, m in maps.items():
        out = jax.block_until_ready(plan_path(m, start, goal, planner=planner, horizon=16))
        risk = float(value(out.states)[0, 0])
        rows.append((f"MPPI on the {dtype} map", "", "", f"P75 risk on the float32 map {risk:.3f}"))


def _top_overlap(ref: np.ndarray, got: np.ndarray, k: int) -> int:
    """How many of the k safest rollouts by ``ref`` are among the k safest by ``got``."""
    return len(set(np.argsort(ref)[:k]) & set(np.argsort(got)[:k]))


def _rank_agreement(ref: np.ndarray, got: np.ndarray) -> str:
    """Spearman's ρ of two rollout scorings and whether they pick the same safest rollout."""
    from scipy.stats import spearmanr

    rho = spearmanr(ref, got).statistic
    best = "same safest rollout" if np.argmin(ref) == np.argmin(got) else "other safest rollout"
    return f"Spearman ρ {rho:.3f}, {best}"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small shapes (smoke run)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--only", choices=("planners", "corridor", "fast", "precision"), default=None
    )
    args = parser.parse_args()

    import jax

    bundle = paper_bundle(args.quick)
    rows = []
    if args.only in (None, "planners"):
        section_planners(args, bundle, rows)
    if args.only in (None, "corridor"):
        from bench_corridor import section_corridor

        section_corridor(args, bundle, rows, part1_map(args, bundle))
    if args.only in (None, "fast"):
        section_fast(args, bundle, rows)
    if args.only in (None, "precision"):
        section_precision(args, bundle, rows)
    print(
        f"# planners and the fast likelihood — {cpu_name()}, jax {jax.__version__}, "
        f"{jax.devices()[0].platform}, float32, weights {'tiny' if args.quick else 'paper()'}"
    )
    print("| what | time / rate | compile | result |")
    print("|---|---|---|---|")
    for row in rows:
        print("| " + " | ".join(row) + " |")


if __name__ == "__main__":
    main()

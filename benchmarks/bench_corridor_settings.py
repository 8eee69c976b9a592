"""The corridor planner's settings against the demonstrator, on the trajectory protocol's
tuning stream (never its test scenes).

Per setting (pieces, α, margin, risk in the loop) the corridor plans every tuning scene of
the bundle's map, as the protocol does, and the table prints the median DTW (the paper's
form), the mean per-step DTW and the mean hazard cost against the demonstrator, with
MPPI's on the same scenes.

    python benchmarks/bench_corridor_settings.py --scenes 20        # ~10 min on 2 cores
"""

import argparse
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from bench_core import cpu_name  # noqa: E402

SETTINGS = {
    "12 pieces": dict(pieces=12),
    "16 pieces": dict(pieces=16),
    "32 pieces": dict(pieces=32),
    "16 pieces, α 0.25": dict(pieces=16, alpha=0.25),
    "12 pieces, margin 5 cm": dict(pieces=12, margin=0.05),
    "12 pieces, margin 8 cm": dict(pieces=12, margin=0.08),
    "16 pieces, margin 3 cm": dict(pieces=16, margin=0.03),
    "16 pieces, margin 5 cm": dict(pieces=16, margin=0.05),
    "16 pieces, margin 8 cm": dict(pieces=16, margin=0.08),
    "32 pieces, margin 5 cm": dict(pieces=32, margin=0.05),
    "32 pieces, margin 8 cm": dict(pieces=32, margin=0.08),
    "16 pieces, margin 10 cm": dict(pieces=16, margin=0.1),
    "16 pieces, margin 12 cm": dict(pieces=16, margin=0.12),
    "32 pieces, margin 10 cm": dict(pieces=32, margin=0.1),
    "16 pieces, risk w = 10": dict(pieces=16, risk=10.0),
}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenes", type=int, default=20, help="tuning-stream scenes")
    p.add_argument("--bundle", help="bundle directory (default: the embedded one)")
    p.add_argument("--stream", type=int, default=2, help="2: the tuning stream")
    p.add_argument("--only", nargs="*", help="the settings to run (default: all)")
    args = p.parse_args()
    from jaxrisk.evaluate.dtw import dtw_cm, dtw_step_cm
    from jaxrisk.evaluate.raters import carried_positions, path_metrics
    from jaxrisk.evaluate.run import trained_demonstrator, trained_world_seed
    from jaxrisk.evaluate.scenes import trajectory_scene
    from jaxrisk.evaluate.trajectory_protocol import TrajectoryProtocol, planned_paths, scene_map
    from jaxrisk.plan.corridor import CorridorPlanner, plan_corridor
    from jaxrisk.plan.smooth import CurveConfig
    from jaxrisk.storage.bundles import load_bundle
    from jaxrisk.storage.shipped import default_bundle
    from jaxrisk.world.sim import World, WorldConfig

    bundle = load_bundle(args.bundle) if args.bundle else default_bundle()
    seed = trained_world_seed(bundle) or 0
    world = World(WorldConfig(seed=seed), trained_demonstrator(bundle) or "own")
    protocol = TrajectoryProtocol()
    settings = {k: v for k, v in SETTINGS.items() if not args.only or k in args.only}
    rows = {name: [] for name in (*settings, "MPPI")}
    failed = dict.fromkeys(rows, 0)
    for i in range(args.scenes):
        scene = trajectory_scene(world, i, stream=args.stream)
        held = scene.boxes[scene.held]
        reference = carried_positions(world, scene.path, scene.lift, held.size[2])
        m = scene_map(world, bundle, scene, protocol, 0)
        paths = {}
        for name, s in settings.items():
            planner = CorridorPlanner(
                pieces=s["pieces"], snap=True, margin=s.get("margin", 0.0),
                curve=CurveConfig(risk_weight=s.get("risk", 0.0)),
            )  # fmt: skip
            try:
                plan = plan_corridor(m["one"], m["start"], m["goal"], planner=planner,
                                     alpha=s.get("alpha", 0.1), bounds=m["slab"])  # fmt: skip
                paths[name] = np.asarray(plan.samples["position"], np.float64)
            except ValueError:
                paths[name] = m["start"][None]  # a failed plan stays: never a better score
                failed[name] += 1
        steps = len(scene.path) - 1
        planned = planned_paths(
            m["one"], m["start"], m["goal"], steps, protocol, 0, bounds=m["slab"]
        )
        paths["MPPI"] = planned["paths"]["mppi"]
        failed["MPPI"] += "mppi" in planned["failed"]
        for name, path in paths.items():
            hazard = path_metrics(world, held, scene.others(), path, scene.place)["hazard_cost"]
            rows[name].append((dtw_cm(path, reference), dtw_step_cm(path, reference), hazard))
    print(f"{cpu_name()}; world seed {seed}; stream {args.stream}, {args.scenes} scenes")
    print(
        "| corridor | DTW median (cm) | DTW per step (cm) | hazard cost | failed |\n"
        "|---|---|---|---|---|"
    )
    for name, r in rows.items():
        r = np.asarray(r)
        print(
            f"| {name} | {np.median(r[:, 0]):.1f} | {r[:, 1].mean():.2f} | {r[:, 2].mean():.3f}"
            f" | {failed[name]} |"
        )


if __name__ == "__main__":
    main()

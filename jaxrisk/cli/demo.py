"""``jaxrisk demo``: the main job on the embedded default bundle."""

import time

from jaxrisk.cli.help import at_least_two
from jaxrisk.cli.options import add_rerun_option


def cmd_demo(args) -> int:
    from jaxrisk.core.budget import check_frame_memory
    from jaxrisk.storage.bundles import load_bundle
    from jaxrisk.storage.shipped import default_bundle
    from jaxrisk.world.demo import ROLLOUTS, run
    from jaxrisk.world.sim import WorldConfig

    if args.world_model and args.frames is not None:
        raise ValueError(
            "--frames sets the candidate rollouts' length; the --world-model loop runs "
            "until the cup is at its goal: drop --frames"
        )
    args.frames = 12 if args.frames is None else args.frames
    world = WorldConfig()
    what = f"--frames {args.frames} × {ROLLOUTS} rollouts"
    check_frame_memory(what, args.frames * ROLLOUTS, world.height, world.width, 1, "fewer frames")
    bundle = load_bundle(args.bundle) if args.bundle else default_bundle()
    start = time.perf_counter()
    if args.world_model:
        return _world_model_demo(args, bundle, start)
    summary = run(args.out, bundle, frames=args.frames, seed=args.seed, rerun=args.rerun)
    print("rollout ranking, safest first (trajectory risk):")
    for i in summary["order"]:
        print(f"  {summary['labels'][i]:24} {summary['trajectory_risk'][i]:.3f}")
    print(
        f"done in {time.perf_counter() - start:.1f} s; wrote risk_rollout_*.png, values.csv, "
        f"value_curves.png, plan.png, corridor.png, frame_pictures.png, ranking.json to {args.out}"
        + (f"; the Rerun recording {args.rerun} (rerun {args.rerun})" if args.rerun else "")
    )
    return 0


def _world_model_demo(args, bundle, start: float) -> int:
    from jaxrisk.world.demo_loop import run

    summary = run(args.out, bundle, seed=args.seed, rerun=args.rerun)
    print(f"the cup past a moving object ({summary['moving_object']}), at most "
          f"{100 * summary['step_m']:g} cm per step:")  # fmt: skip
    for name, r in summary["runs"].items():
        print(
            f"  {name:11} {r['steps']:3d} steps, reached {'yes' if r['reached'] else 'no '}, "
            f"hit the moving object {'yes' if r['collided_with_moving_object'] else 'no'}, "
            f"peak frame value {r['peak_value']:.3f}"
        )
    print(
        f"imagined frames: {summary['replans_per_s']:.1f} replans/s "
        f"({summary['planner']['samples']} candidates × {summary['planner']['horizon']} steps, "
        f"{summary['planner']['iterations']} iterations; first plan {summary['first_plan_s']:.1f}"
        f" s with compilation); done in {time.perf_counter() - start:.1f} s; wrote loop.mp4, "
        f"loop_frames.png, loop_values.png, loop_values.csv, summary.json to {args.out}"
        + (f"; the Rerun recording {args.rerun} (rerun {args.rerun})" if args.rerun else "")
    )
    return 0


def add_parser(sub) -> None:
    de = sub.add_parser(
        "demo",
        help="a held cup over candidate rollouts past a laptop (default model)",
        examples=(
            "jaxrisk demo --out out/",
            "jaxrisk demo --out out/ --bundle my_bundle/",
            "jaxrisk demo --out out/ --rerun demo.rrd        # then: rerun demo.rrd",
            "jaxrisk demo --out loop/ --world-model         # planning on imagined frames",
        ),
    )
    de.add_argument("--out", required=True, help="output directory")
    de.add_argument("--bundle", help="model bundle directory (default: the embedded one)")
    de.add_argument(
        "--frames",
        type=at_least_two,
        default=None,
        help="frames per rollout (start to goal; default 12)",
    )
    de.add_argument("--seed", type=int, default=0, help="scene and rollout seed")
    de.add_argument(
        "--world-model",
        action="store_true",
        help="the closed loop instead: the cup carried past an object that moves, MPPI on "
        "imagined frames replanning every step against the first frame's static map "
        "(loop.mp4, loop_values.png)",
    )
    add_rerun_option(de)
    de.set_defaults(func=cmd_demo)

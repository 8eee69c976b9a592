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

    world = WorldConfig()
    what = f"--frames {args.frames} × {ROLLOUTS} rollouts"
    check_frame_memory(what, args.frames * ROLLOUTS, world.height, world.width, 1, "fewer frames")
    bundle = load_bundle(args.bundle) if args.bundle else default_bundle()
    start = time.perf_counter()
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


def add_parser(sub) -> None:
    de = sub.add_parser(
        "demo",
        help="a held cup over candidate rollouts past a laptop (default model)",
        examples=(
            "jaxrisk demo --out out/",
            "jaxrisk demo --out out/ --bundle my_bundle/",
            "jaxrisk demo --out out/ --rerun demo.rrd        # then: rerun demo.rrd",
        ),
    )
    de.add_argument("--out", required=True, help="output directory")
    de.add_argument("--bundle", help="model bundle directory (default: the embedded one)")
    de.add_argument(
        "--frames", type=at_least_two, default=12, help="frames per rollout (start to goal)"
    )
    de.add_argument("--seed", type=int, default=0, help="scene and rollout seed")
    add_rerun_option(de)
    de.set_defaults(func=cmd_demo)

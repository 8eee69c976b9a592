"""``jaxrisk evaluate``: the paper's two experiments on held-out synthetic scenes.

Value protocol (Table 1): five candidate streams per scene ranked by the bundle (first
and last 10 frames, P75, mean) against the demonstrator's own hazard model, with
ablations. Trajectory protocol (Table 2): the corridor planner, MPPI, the straight line
and a uniform-radius planner against the demonstrator's carry (DTW, hazard cost,
clearance). With --recordings: the planners against your own recorded carries instead.
One output set: report.md, summary.json, values.csv, trajectories.csv, dtw.png, scenes/
(recorded.csv with --recordings).
"""


def add_parsers(sub) -> None:
    from jaxrisk.cli.help import non_negative_int, positive_int

    p = sub.add_parser(
        "evaluate", help="the paper's experiments on held-out scenes", description=__doc__
    )
    p.add_argument("--bundle", help="bundle directory (default: the embedded one)")
    p.add_argument("--out", required=True, help="output folder (new, empty or an evaluation)")
    p.add_argument("--value-scenes", type=non_negative_int, default=50,
                   help="value-protocol scenes (0: skip it)")  # fmt: skip
    p.add_argument("--trajectory-scenes", type=non_negative_int, default=50,
                   help="trajectory-protocol scenes (0: skip it)")  # fmt: skip
    p.add_argument("--quick", action="store_true",
                   help="a smoke test of every stage: 2 value, 1 trajectory scene")  # fmt: skip
    p.add_argument("--recordings", nargs="+", metavar="REC",
                   help="your recordings (.npz or folders in the project format, with "
                   "feature grids): plan each carry and compare with it")  # fmt: skip
    p.add_argument("--world-seed", type=non_negative_int, default=None,
                   help="the synthetic world the bundle was trained in (default: the one "
                   "its training record names)")  # fmt: skip
    p.add_argument("--seed", type=non_negative_int, default=0, help="the evaluation's seed")
    p.add_argument("--pieces", type=positive_int, default=12, help="corridor Bézier pieces")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def run(args) -> int:
    from jaxrisk.evaluate.run import QUICK, evaluate_bundle
    from jaxrisk.evaluate.trajectory_protocol import TrajectoryProtocol
    from jaxrisk.evaluate.value_protocol import ValueProtocol
    from jaxrisk.io.bundles import load_bundle
    from jaxrisk.world.shipped import default_bundle

    bundle = load_bundle(args.bundle) if args.bundle else default_bundle()
    recorded = None
    if args.recordings:
        value, trajectory = None, None
        recorded = TrajectoryProtocol(pieces=args.pieces)
        if args.quick:
            raise ValueError("--quick runs the synthetic protocols; drop it with --recordings")
    elif args.quick:
        value, trajectory = QUICK["value"], QUICK["trajectory"]
    else:
        value = ValueProtocol(scenes=args.value_scenes) if args.value_scenes else None
        trajectory = (
            TrajectoryProtocol(scenes=args.trajectory_scenes, pieces=args.pieces)
            if args.trajectory_scenes
            else None
        )
        if value is None and trajectory is None:
            raise ValueError("--value-scenes and --trajectory-scenes are both 0: nothing to do")
    summary = evaluate_bundle(
        bundle, args.out, value=value, trajectory=trajectory, recordings=args.recordings,
        recorded_settings=recorded, world_seed=args.world_seed,
        seed=args.seed, bundle_name=args.bundle or "embedded default",
        progress=not args.no_progress,
    )  # fmt: skip
    from jaxrisk.evaluate.report import recorded_table, trajectory_table, value_table

    if "value" in summary:
        print(value_table(summary["value"]))
    if "trajectory" in summary:
        print(trajectory_table(summary["trajectory"]))
    if "recorded" in summary:
        print(recorded_table(summary["recorded"]))
    print(f"wrote {args.out}/report.md ({summary['seconds']:.0f} s)")
    return 0

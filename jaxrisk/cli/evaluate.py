"""``jaxrisk evaluate``: the paper's two experiments on held-out synthetic scenes.

Value protocol (Table 1): five candidate streams per scene ranked by the bundle (first
and last 10 frames, P75, mean) against the demonstrator's own hazard model, with
ablations. Trajectory protocol (Table 2): the corridor planner, MPPI, the straight line
and a uniform-radius planner against the demonstrator's carry (DTW, hazard cost,
clearance). With --recordings: the planners against your own recorded carries instead —
recordings in the project format with feature grids as they are, any recording of
`jaxrisk score`'s kinds (the authors' folders, videos with depth, TUM, ROS 2 bags) with
--backbone and the held object's positions (--held-trajectory, --held-masks, --held-pose).
With --demonstrations N (or --curve N,N,...) a bundle and the learned policy are both
trained on the world's first N demonstrations and the trajectory protocol runs with them
(--unseen: a fifth of the categories left out of training, scenes of seen and unseen
objects side by side). --cluttered: the trajectory protocol on cluttered scenes too
(objects added beside the carry's line), a table of its own. One output set: report.md,
report.html, summary.json, values.csv, trajectories.csv, dtw.png, scenes/ (recorded.csv
with --recordings; curve.png, curve.csv with a curve).
"""


def add_parser(sub) -> None:
    from jaxrisk.cli.help import non_negative_float, non_negative_int, positive_int
    from jaxrisk.cli.options import D, add_source_options

    p = sub.add_parser(
        "evaluate",
        help="the paper's experiments on held-out scenes",
        description=__doc__,
        examples=(
            "jaxrisk evaluate --out eval/ --quick",
            "jaxrisk evaluate --out eval/ --bundle my_bundle/ --value-scenes 50",
        ),
    )
    p.add_argument("--bundle", help="bundle directory (default: the embedded one)")
    p.add_argument("--out", required=True, help="output folder (new, empty or an evaluation)")
    p.add_argument(
        "--value-scenes",
        type=non_negative_int,
        default=150,
        help="value-protocol scenes (0: skip it)" + D,
    )
    p.add_argument(
        "--value-protocol",
        choices=("paper", "distance"),
        default="paper",
        help="paper: the paper's streams, all coming right up to what they approach (gaps "
        "2–4 cm, P75 of a frame); distance: gaps 2–20 cm, so how close matters too (P99 of "
        "a frame, the camera further ahead; docs/evaluation.md)" + D,
    )
    p.add_argument(
        "--value-gaps",
        type=non_negative_float,
        nargs=2,
        default=None,
        metavar=("LOW", "HIGH"),
        help="the gap (m) each value candidate stops short of its object, drawn uniformly "
        "from LOW…HIGH (default: the --value-protocol's, 0.02 0.04 or 0.02 0.2)",
    )
    p.add_argument(
        "--demonstrator",
        metavar="own|prior|CSV",
        default=None,
        help="whose hazard table the synthetic world's demonstrator and raters follow: "
        "own (a person's own, disagreeing with the graded prior), prior (the graded "
        "table itself) or a ratings CSV of your own (default: the one the bundle's "
        "training record names, else own)",
    )
    p.add_argument(
        "--trajectory-scenes",
        type=non_negative_int,
        default=50,
        help="trajectory-protocol scenes (0: skip it)",
    )
    p.add_argument(
        "--closed-loop-scenes",
        type=non_negative_int,
        default=0,
        metavar="N",
        help="the closed-loop protocol on N held-out scenes, each static and with an "
        "object moving across the carry: MPPI on imagined frames in the loop against MPPI "
        "on the first frame's map and the straight line (~1 min a scene on 2 cores; "
        "0: skip it)" + D,
    )
    many = p.add_mutually_exclusive_group()
    many.add_argument(
        "--demonstrations",
        type=positive_int,
        default=None,
        metavar="N",
        help="train a bundle and the learned policy on the world's first N demonstrations "
        "and run the trajectory protocol with both (--bundle then serves the value "
        "protocol only)",
    )
    many.add_argument(
        "--curve",
        default=None,
        metavar="N,N,...",
        help="the same for each N (e.g. 30,100,300,1000,3600): curve.png and curve.csv",
    )
    p.add_argument(
        "--unseen",
        action="store_true",
        help="with --demonstrations / --curve: leave a seeded fifth of the categories out "
        "of training and report scenes of seen and of unseen objects side by side",
    )
    p.add_argument(
        "--cluttered",
        action="store_true",
        help="the trajectory protocol on cluttered scenes too (1–2 objects more beside the "
        "carry's line: the demonstration passes several central objects), a table of its own",
    )
    p.add_argument(
        "--cache",
        metavar="DIR",
        default=None,
        help="where --demonstrations / --curve keep trained learners by content and each "
        "point's results, so a rerun or an interrupted curve is cheap (default: "
        "$XDG_CACHE_HOME/jaxrisk/learners or ~/.cache/jaxrisk/learners)",
    )
    p.add_argument(
        "--policy-epochs",
        type=positive_int,
        default=400,
        help="the learned policy's most training epochs" + D,
    )
    p.add_argument(
        "--policy-patience",
        type=non_negative_int,
        default=40,
        help="stop the policy's training after this many epochs without a better "
        "validation loss (0: train every epoch)" + D,
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="a smoke test of every stage: 2 value, 1 trajectory scene, small closed-loop "
        "planners (--value-scenes 0 / --trajectory-scenes 0 still skip a protocol)",
    )
    p.add_argument(
        "--recordings",
        nargs="+",
        metavar="REC",
        help="your recordings: plan each carry and compare with it (project "
        "format with feature grids, or any kind with --backbone); paths, quoted glob "
        "patterns or dataset roots, as jaxrisk score --input takes",
    )
    p.add_argument(
        "--backbone",
        metavar="DIR_OR_HUB_ID",
        help="DINOv3 checkpoint giving the recordings' features from their RGB "
        "(needed for recordings without feature grids)",
    )
    p.add_argument(
        "--held",
        metavar="NAME",
        default="solo cup",
        help="the held object's category in recordings that do not name it "
        "(project recordings do)" + D,
    )
    p.add_argument(
        "--held-radius",
        type=non_negative_float,
        default=0.06,
        metavar="M",
        help="points this close to the held position in the observation are "
        "the held object itself, left out of the map" + D,
    )
    p.add_argument(
        "--world-seed",
        type=non_negative_int,
        default=None,
        help="the synthetic world the bundle was trained in (default: the one "
        "its training record names)",
    )
    p.add_argument("--seed", type=non_negative_int, default=0, help="the evaluation's seed")
    p.add_argument("--pieces", type=positive_int, default=32, help="corridor Bézier pieces" + D)
    p.add_argument(
        "--corridor-margin",
        type=non_negative_float,
        default=0.08,
        metavar="M",
        help="metres the corridor keeps beyond the α-balls" + D,
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_source_options(p, "non-project --recordings", chunk=False)
    p.set_defaults(func=run)


def recorded_carries(args, bundle) -> list:
    """``--recordings`` as :class:`~jaxrisk.evaluate.recorded.Carries`, each opened and
    checked before any work: project recordings as they are (or through the backbone),
    others through the backbone with their held positions."""
    from jaxrisk.cli.recordings import open_sources
    from jaxrisk.evaluate.recorded import project_carries, source_carries
    from jaxrisk.readers.datasets import expand_inputs
    from jaxrisk.readers.sources import recording_kind

    named = expand_inputs(args.recordings, "--recordings")  # patterns and dataset roots
    paths = [path for _, path in named]
    kinds = [recording_kind(path) for path in paths]
    features = backbone_features(args.backbone, bundle) if args.backbone else None
    others = [p for p, k in zip(paths, kinds, strict=True) if k != "project"]
    if others and features is None:
        kind = kinds[paths.index(others[0])]
        raise ValueError(
            f"{others[0]}: a {kind} recording has no feature grids: give --backbone (the "
            "DINOv3 checkpoint the bundle was trained on)"
        )
    given = {
        flag: getattr(args, flag.lstrip("-").replace("-", "_"), None) or []
        for flag in ("--held-trajectory", "--held-masks", "--held-pose", "--camera-pose")
    }
    if not others and (used := [flag for flag, v in given.items() if v]):
        raise ValueError(
            f"{used[0]}: every --recordings is a project recording, which carries its own "
            "held positions and poses; the option applies to other kinds only — drop it"
        )
    opened = iter([])
    if others:
        sources, positions = open_sources(args, others, "non-project --recordings")
        positions = positions or [None] * len(sources)
        opened = iter(zip(sources, positions, strict=True))
    carries = []
    for (name, path), kind in zip(named, kinds, strict=True):
        try:
            if kind == "project":
                carries.append(project_carries(path, features, name))
            else:
                source, pos = next(opened)
                carries.append(source_carries(source, args.held, features, pos, args.held_radius))
        except (ValueError, KeyError) as err:  # which of several recordings it was
            message = str(err.args[0]) if isinstance(err, KeyError) and err.args else str(err)
            if path in message or (name and name in message):
                raise
            raise ValueError(f"--recordings {name or path}: {message}") from err
    return carries


def backbone_features(path: str, bundle):
    """``rgb [H, W, 3]`` → the backbone's unit feature grid ``[1, h, w, c]``."""
    import numpy as np

    from jaxrisk.backbone.model import DINOv3
    from jaxrisk.backbone.rgbd import RGBDScorer

    rgbd = RGBDScorer(DINOv3.from_pretrained(path), bundle)  # checks the feature width
    return lambda rgb: np.asarray(rgbd.features(np.asarray(rgb)[None, None])[0])


def learners_cache() -> str:
    """The default cache of trained learners: ``$XDG_CACHE_HOME/jaxrisk/learners``."""
    import os

    root = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(root, "jaxrisk", "learners")


def run(args) -> int:
    import dataclasses

    from jaxrisk.evaluate.closed_loop import ClosedLoopProtocol
    from jaxrisk.evaluate.policy import PolicyConfig
    from jaxrisk.evaluate.run import QUICK, evaluate_bundle
    from jaxrisk.evaluate.trajectory_protocol import TrajectoryProtocol
    from jaxrisk.evaluate.value_protocol import ValueProtocol
    from jaxrisk.prior.calibration import bundle_priors
    from jaxrisk.storage.bundles import load_bundle
    from jaxrisk.storage.shipped import default_bundle, default_bundle_path

    bundle = load_bundle(args.bundle) if args.bundle else default_bundle()
    demonstrator = args.demonstrator
    if demonstrator is not None and demonstrator not in ("own", "prior"):
        import os

        from jaxrisk.prior.ratings import risk_lut_from_csv

        if not os.path.isfile(demonstrator):
            raise ValueError(
                f"--demonstrator {demonstrator!r}: not own, prior or a ratings CSV file"
            )
        demonstrator = risk_lut_from_csv(demonstrator, bundle.risk_lut.names, unknown="skip")
    llm, calibrated, _ = bundle_priors(bundle, args.bundle or default_bundle_path())
    recorded = recordings = None
    if args.recordings:
        value, trajectory = None, None
        recorded = TrajectoryProtocol(pieces=args.pieces, margin=args.corridor_margin)
        if args.quick:
            raise ValueError("--quick runs the synthetic protocols; drop it with --recordings")
        if args.curve or args.demonstrations or args.cluttered:
            raise ValueError(
                "--demonstrations / --curve / --cluttered run the synthetic trajectory "
                "protocol; drop them with --recordings"
            )
        if args.closed_loop_scenes:
            raise ValueError("--closed-loop-scenes runs in the synthetic world; drop it with "
                             "--recordings")  # fmt: skip
        recordings = recorded_carries(args, bundle)
    elif args.backbone:
        raise ValueError("--backbone computes your recordings' features: give --recordings")
    elif args.quick:  # the quick protocols, each skipped where its scenes are 0
        value = QUICK["value"] if args.value_scenes else None
        trajectory = QUICK["trajectory"] if args.trajectory_scenes else None
        if args.curve or args.demonstrations:  # a smoke test of the curve: 5 scenes a point
            value, trajectory = None, dataclasses.replace(trajectory, scenes=5)
    else:
        try:  # the gaps are checked even when the protocol is skipped
            preset = ValueProtocol.distance if args.value_protocol == "distance" else ValueProtocol
            changes = {} if args.value_gaps is None else dict(gaps=tuple(args.value_gaps))
            value = preset(scenes=args.value_scenes or 1, **changes)
        except ValueError as e:
            raise ValueError(f"--value-gaps {' '.join(map(str, args.value_gaps))}: {e}") from None
        value = value if args.value_scenes else None
        policy = PolicyConfig(epochs=args.policy_epochs, patience=args.policy_patience or None)
        trajectory = (
            TrajectoryProtocol(
                scenes=args.trajectory_scenes,
                pieces=args.pieces,
                margin=args.corridor_margin,
                policy=policy,
            )
            if args.trajectory_scenes
            else None
        )
        if value is None and trajectory is None and not args.closed_loop_scenes:
            raise ValueError(
                "--value-scenes, --trajectory-scenes and --closed-loop-scenes are all 0: "
                "nothing to do"
            )
    closed_loop = None
    if args.closed_loop_scenes:
        closed_loop = QUICK["closed_loop"] if args.quick else ClosedLoopProtocol()
        closed_loop = dataclasses.replace(closed_loop, scenes=args.closed_loop_scenes)
    curve = None
    if args.demonstrations is not None:
        curve = (args.demonstrations,)
    elif args.curve is not None:
        from jaxrisk.evaluate.curve import parse_counts

        try:
            curve = parse_counts(args.curve)
        except ValueError as e:
            raise ValueError(f"--curve {args.curve}: {e}") from None
    if curve is not None and trajectory is None:
        raise ValueError("--demonstrations / --curve run the trajectory protocol: "
                         "--trajectory-scenes must be ≥ 1")  # fmt: skip
    if args.cluttered and trajectory is None:
        raise ValueError(
            "--cluttered runs the trajectory protocol: --trajectory-scenes must be ≥ 1"
        )
    if args.unseen and curve is None:
        raise ValueError("--unseen: give --demonstrations N or --curve (the bundle's own "
                         "training saw every category)")  # fmt: skip
    if curve is not None and curve[0] < 2:
        raise ValueError(f"--demonstrations {curve[0]}: at least 2 (one recording's carries)")
    cache = None
    if curve is not None:
        import os

        cache = args.cache or learners_cache()
        if os.path.exists(cache) and not os.path.isdir(cache):
            raise ValueError(f"--cache {cache}: a file, not a folder of trained learners")
    summary = evaluate_bundle(
        bundle,
        args.out,
        value=value,
        trajectory=trajectory,
        closed_loop=closed_loop,
        recordings=recordings,
        recorded_settings=recorded,
        world_seed=args.world_seed,
        demonstrator=demonstrator,
        llm=llm,
        calibrated=calibrated,
        curve=curve,
        unseen=args.unseen,
        cluttered=args.cluttered,
        cache=cache,
        seed=args.seed,
        bundle_name=args.bundle or "embedded default",
        progress=not args.no_progress,
    )
    from jaxrisk.evaluate.outputs import (
        closed_loop_table,
        curve_table,
        kinds_table,
        recorded_table,
        trajectory_table,
        value_table,
    )

    if "value" in summary:
        print(value_table(summary["value"]))
    if "trajectory" in summary:
        print(trajectory_table(summary["trajectory"]))
        print(kinds_table(summary["trajectory"]))
    if "trajectory_unseen" in summary:
        print("unseen objects:")
        print(trajectory_table(summary["trajectory_unseen"]))
    if "trajectory_cluttered" in summary:
        print("cluttered scenes:")
        print(trajectory_table(summary["trajectory_cluttered"]))
        print(kinds_table(summary["trajectory_cluttered"]))
    if "closed_loop" in summary:
        print(closed_loop_table(summary["closed_loop"]))
    if "curve" in summary:
        print(curve_table(summary["curve"]))
    if "recorded" in summary:
        print(recorded_table(summary["recorded"]))
    print(f"wrote {args.out}/report.md and report.html ({summary['seconds']:.0f} s)")
    return 0

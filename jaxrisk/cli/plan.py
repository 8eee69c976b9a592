"""``jaxrisk plan``: one observation, a held object, start and goal → a planned path.

Builds the observation's risk map, plans with MPPI, CEM or the gradient planner, and
writes one output set (swapped in whole): ``plan.json``, ``plan.csv``, ``plan.png`` and
``map/points.ply``, ``map/buffers.ply``. ``--planner corridor`` is the paper's planner:
``plan.json`` then holds the certificate (the curve's hull-bound and sampled clearance to
the α-balls), ``plan.csv`` the curve every ``--dt`` seconds (time, position, velocity,
acceleration, clearance), ``plan.png`` a section through the balls, the corridor and the
curve, with ``curve.ply`` and ``corridor.ply`` beside ``map/``.
"""

import argparse
import time

import numpy as np

from jaxrisk.cli.help import check_output_set, positive_float, positive_int
from jaxrisk.cli.options import add_matmul_option, add_risk_options

PLANNERS = ("mppi", "cem", "gradient", "corridor")


def make_planner(args):
    from jaxrisk.plan import CEM, MPPI, GradientPlanner

    if args.planner == "mppi":
        return MPPI(samples=args.samples, iterations=args.iterations)
    if args.planner == "cem":
        return CEM(
            samples=args.samples,
            iterations=args.iterations,
            elites=max(1, min(args.samples, args.samples // 16 or 1)),
        )
    return GradientPlanner(steps=args.iterations * 10, restarts=max(1, args.samples // 64))


def check_counts(args) -> None:
    """Refuse a planner's counts over the memory budget before the map is built (the
    library checks them again where it reads them)."""
    distance = float(np.linalg.norm(np.subtract(args.goal, args.start)))
    if args.planner == "corridor":
        from jaxrisk.plan.corridor import check_corridor_budget

        check_corridor_budget(corridor_planner(args), args.pieces, distance)
    else:
        from jaxrisk.plan.paths import check_plan_budget

        check_plan_budget(make_planner(args), args.horizon)


def rerun_plan(args, bundle, obs, one, alpha, plan, line=None, samples=None) -> None:
    """``--rerun``: the observation's frames, the map with its α-balls, the plan (and its
    values), the straight line and the planner's samples coloured by their cost."""
    if not args.rerun:
        return
    from jaxrisk.writers.rerun_log import RerunLog

    with RerunLog(args.rerun, bundle, [args.held]) as rlog:
        rlog.observation(obs)
        rlog.risk_map(one, alpha=alpha)
        rlog.path("plan", plan["positions"])
        if "values" in plan:
            rlog.plan_values(plan["values"], plan.get("valid"))
        if line is not None:
            rlog.path("line", line["positions"])
        if samples is not None:
            paths, costs = (np.asarray(a) for a in samples)
            finite = np.isfinite(costs)
            low, high = (costs[finite].min(), costs[finite].max()) if finite.any() else (0, 1)
            shade = np.where(finite, (costs - low) / max(float(high - low), 1e-12), 1.0)
            rlog.path("samples", paths, values=shade)


def cmd_plan(args) -> int:
    import jax

    from jaxrisk.cli.options import check_rerun
    from jaxrisk.cli.timing import timed
    from jaxrisk.core.config import ScoreConfig
    from jaxrisk.core.inputs import held_objects
    from jaxrisk.core.values import FrameQuantile
    from jaxrisk.maps.buffer import buffer_radii
    from jaxrisk.maps.build import build_risk_map
    from jaxrisk.maps.riskmap import PointSet
    from jaxrisk.plan.costs import held_object
    from jaxrisk.plan.outcome import HAZARD_DISTANCE, picture_data, plan_report
    from jaxrisk.plan.paths import plan_path
    from jaxrisk.readers.observation import read_observation
    from jaxrisk.storage.bundles import load_bundle
    from jaxrisk.storage.shipped import default_bundle
    from jaxrisk.writers.plan_set import write_plan_set
    from jaxrisk.writers.plans import path_document, plan_csv, plan_figure

    check_output_set(args.out, "plan.json", "plan")
    check_rerun(args)
    if not 0.0 <= args.quantile <= 1.0:
        raise ValueError(f"--quantile must be in [0, 1], got {args.quantile}")
    if args.costmap is not None and (args.planner == "corridor" or args.alpha is not None):
        raise ValueError(
            "--costmap: the α-balls (--alpha, --planner corridor) need the exact map's points; "
            "drop --costmap, or plan with mppi|cem|gradient without --alpha"
        )
    check_counts(args)  # every count within the memory budget before any work
    obs = read_observation(args.input, args.frame)
    bundle = load_bundle(args.bundle) if args.bundle else default_bundle()
    config = ScoreConfig(
        frame_stat=FrameQuantile(args.quantile),
        matmul_dtype=args.matmul_dtype,
        risk=args.risk,
        kappa=args.kappa,
    )
    held = held_objects(bundle, names=[args.held], prior=config.prior)
    points = PointSet(args.points, args.voxel_size)
    t0 = time.perf_counter()
    rmap = build_risk_map(
        bundle,
        obs["features"],
        obs["depth"],
        held,
        intrinsics=obs["intrinsics"],
        poses=obs["poses"],
        valid=obs["valid"],
        points=points,
        config=config,
    )
    map_s = time.perf_counter() - t0
    if args.planner == "corridor":

        def on_plan(one, alpha, plan):
            rerun_plan(args, bundle, obs, one, alpha, plan)

        return cmd_corridor(args, rmap, map_s, on_plan)
    planner = make_planner(args)
    kwargs = dict(
        planner=planner,
        horizon=args.horizon,
        alpha=args.alpha,
        constraint=args.constraint,
        key=jax.random.key(args.seed),
    )
    target, cmap, costmap_s = rmap, None, None
    if args.costmap is not None:  # search on the costmap, re-rank on the exact map
        from jaxrisk.maps.costmap_build import build_costmap

        t0 = time.perf_counter()
        cmap = jax.block_until_ready(build_costmap(held_object(rmap, 0), args.costmap))
        costmap_s = time.perf_counter() - t0
        target, kwargs = cmap, kwargs | dict(exact=rmap)
    result, timing = timed(plan_path, target, args.start, args.goal, **kwargs)

    one = held_object(rmap, 0)
    buffer = None if args.alpha is None else buffer_radii(one, args.alpha)
    report = plan_report(one, result, args.start, args.goal, buffer)
    world_to_camera = None if obs["poses"] is None else np.linalg.inv(obs["poses"][0])
    data = picture_data(bundle, obs, held, config, one, report, args.start, args.goal)
    title = f"risk at {HAZARD_DISTANCE * 100:.0f} cm, held: {args.held}"
    picture = plan_figure(data, obs["intrinsics"], title, world_to_camera)
    doc = dict(
        held=args.held,
        planner=dict(name=args.planner)
        | {k: v for k, v in vars(planner).items() if isinstance(v, int | float | bool | None)}
        | dict(anchor_end=True),  # plan_path anchors the noise at the goal
        horizon=args.horizon,
        start=list(args.start),
        goal=list(args.goal),
        alpha=args.alpha,
        constraint=None if args.alpha is None else args.constraint,
        seed=args.seed,
        map=dict(
            points=rmap.size,
            point_set=args.points,
            frame_quantile=args.quantile,
            trajectory_stat="mean",
            frames=int(len(obs["features"])),
            matmul_dtype=args.matmul_dtype,
        ),
        cost=report["cost"],
        plan=path_document(report["plan"], args.goal),
        straight_line=path_document(report["line"], args.goal),
        seconds=dict(
            map=round(map_s, 3), plan=round(timing.total, 3), plan_compile=round(timing.compile, 3)
        ),
    )
    if cmap is not None:
        doc["costmap"] = dict(
            resolution=args.costmap, nodes=list(cmap.shape), reranked_on_map=16, files="costmap/"
        )
        doc["seconds"]["costmap"] = round(costmap_s, 3)
    extra = {}
    if cmap is not None:
        from jaxrisk.writers.costmaps import export_costmap

        frame = "camera" if obs["poses"] is None else "world"
        extra["costmap"] = lambda where: export_costmap(
            cmap, where, [args.held], height=args.start[2], frame=frame
        )
    plan = report["plan"]
    csv_text = plan_csv(plan["positions"], plan["values"], plan["valid"], plan.get("clearance"))
    write_plan_set(args.out, doc, csv_text, picture, one, args.alpha or 0.1, extra)
    samples = None if result.samples is None else (result.samples, result.sample_costs)
    rerun_plan(args, bundle, obs, one, args.alpha or 0.1, report["plan"], report["line"], samples)
    line = report["line"]
    print(
        f"map: {rmap.size:,} points ({args.points}) in {map_s:.2f} s; {args.planner} plan in "
        f"{timing.total:.2f} s ({timing.compile:.2f} s of it compiling)"
    )
    print(
        f"plan risk {report['plan']['risk']:.3f} vs straight line {line['risk']:.3f}; "
        f"length {report['plan']['length']:.2f} m vs {line['length']:.2f} m"
    )
    if cmap is not None:
        nodes = "×".join(str(n) for n in cmap.shape)
        print(
            f"costmap: {nodes} nodes at {args.costmap} m in {costmap_s:.2f} s (with compilation); "
            "planned on it, the best candidates re-ranked on the exact map"
        )
    extra = ", costmap/ (map_server PGM + YAML, .npz, PNG)" if cmap is not None else ""
    print(
        f"wrote plan.json, plan.csv, plan.png, map/points.ply, map/buffers.ply{extra} to {args.out}"
    )
    return 0


def add_corridor_options(pl) -> None:
    """The corridor planner's options on the ``plan`` parser."""
    from jaxrisk.cli.help import non_negative_float, positive_float, positive_int

    group = pl.add_argument_group("corridor planner (--planner corridor)")
    group.add_argument("--pieces", type=positive_int, default=16, help="Bézier pieces")
    group.add_argument(
        "--margin", type=non_negative_float, default=0.0, help="metres beyond the α-balls"
    )
    group.add_argument("--speed", type=positive_float, default=0.2, help="mean speed, m/s")
    group.add_argument(
        "--dt", type=positive_float, default=0.02, help="seconds between plan.csv rows"
    )
    group.add_argument(
        "--snap", action="store_true", help="move a start or goal inside a ball out of it"
    )
    group.add_argument(
        "--risk-weight",
        type=non_negative_float,
        default=0.0,
        help="weigh the map risk beyond the hard constraint (0: the paper's planner)",
    )


def corridor_planner(args):
    """The :class:`~jaxrisk.plan.corridor.CorridorPlanner` of the options."""
    from jaxrisk.plan.corridor import CorridorPlanner
    from jaxrisk.plan.smooth import CurveConfig

    return CorridorPlanner(
        pieces=args.pieces,
        margin=args.margin,
        speed=args.speed,
        dt=args.dt,
        snap=args.snap,
        curve=CurveConfig(risk_weight=args.risk_weight),
    )


def cmd_corridor(args, rmap, map_s: float, on_plan=None) -> int:
    """Plan, write the set, print a summary (the map is built by ``cmd_plan``);
    ``on_plan(one, alpha, plan)`` sees the single-held map and the plan (``--rerun``)."""
    from jaxrisk.cli.logs import log
    from jaxrisk.cli.timing import timed
    from jaxrisk.maps.buffer import buffer_radii
    from jaxrisk.plan.corridor import plan_corridor
    from jaxrisk.plan.costs import held_object
    from jaxrisk.plan.polytopes import balls_of
    from jaxrisk.plan.seeds import clearance_at
    from jaxrisk.writers.corridor_picture import corridor_figure, section
    from jaxrisk.writers.corridors import (
        corridor_document,
        curve_csv,
        write_corridor_ply,
        write_curve_ply,
    )
    from jaxrisk.writers.plan_set import write_plan_set

    alpha = 0.1 if args.alpha is None else args.alpha
    planner = corridor_planner(args)
    plan, timing = timed(plan_corridor, rmap, args.start, args.goal, planner=planner, alpha=alpha)
    one = held_object(rmap, 0)
    balls = balls_of(one, buffer_radii(one, alpha))
    clearance = clearance_at(plan.samples["position"], balls)  # exact, float64
    doc = dict(
        held=args.held,
        planner=dict(
            name="corridor",
            pieces=args.pieces,
            margin=args.margin,
            speed=args.speed,
            dt=args.dt,
            snap=args.snap,
            risk_weight=args.risk_weight,
        ),
        start=list(args.start),
        goal=list(args.goal),
        map=dict(
            points=rmap.size,
            point_set=args.points,
            frame_quantile=args.quantile,
            matmul_dtype=args.matmul_dtype,
        ),
        corridor=corridor_document(plan),
        seconds=dict(
            map=round(map_s, 3), plan=round(timing.total, 3), plan_compile=round(timing.compile, 3)
        ),
    )
    title = f"corridor plan for {args.held}, alpha {alpha:g}"
    picture = corridor_figure(
        section(plan, balls, np.asarray(one.points)[np.asarray(one.weight) > 0]), title
    )
    extra = {
        "curve.ply": lambda path: write_curve_ply(path, plan, clearance),
        "corridor.ply": lambda path: write_corridor_ply(path, plan),
    }
    write_plan_set(args.out, doc, curve_csv(plan, clearance), picture, one, alpha, extra)
    if on_plan is not None:
        on_plan(one, alpha, dict(positions=plan.samples["position"]))
    verdict = "certified" if plan.certified else "NOT certified"
    gaps = (
        f"clearance ≥ {plan.clearance_bound:.4f} m (hull bound), {plan.clearance_sampled:.4f} m"
        " sampled"
        if np.isfinite(plan.clearance_bound)
        else "no point of the map has a ball at this α"
    )
    print(
        f"map: {rmap.size:,} points ({args.points}) in {map_s:.2f} s; corridor plan "
        f"({plan.seed_kind} seed, {plan.ctrl.shape[0]} pieces) in {timing.total:.2f} s "
        f"({timing.compile:.2f} s of it compiling)"
    )
    print(
        f"curve {verdict} outside the α = {alpha:g} balls: {gaps}; length {plan.length:.2f} m, "
        f"{float(np.sum(plan.durations)):.2f} s; map risk {plan.risk:.3f}"
    )
    for note in plan.notes:
        log().warning(note)
    print(f"wrote plan.json, plan.csv, plan.png, curve.ply, corridor.ply, map/ to {args.out}")
    return 0


def _point(text: str) -> float:
    try:
        return float(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"expected a number in metres, got {text!r}") from err


def add_parser(sub) -> None:
    pl = sub.add_parser(
        "plan",
        help="plan a held object's path through one observation's risk map",
        examples=(
            "jaxrisk plan --input obs.npz --start 0 0 0.6 --goal 0.3 0 0.6 --out plan/",
            "jaxrisk plan --input obs.npz --start 0 0 0.6 --goal 0.3 0 0.6 --out plan/ "
            "--planner corridor",
            "jaxrisk plan --input obs.npz --start 0 0 0.6 --goal 0.3 0 0.6 --out plan/ "
            "--costmap 0.04",
        ),
        description="Build the risk map of one observation (an .npz with features, depth, "
        "intrinsics[, poses, valid] or a recording with a feature_grid) and plan a path for "
        "the held object from --start to --goal (world frame, metres; the camera frame "
        "without poses).",
    )
    pl.add_argument("--input", required=True, help="observation .npz or recording")
    pl.add_argument(
        "--start",
        type=_point,
        nargs=3,
        required=True,
        metavar=("X", "Y", "Z"),
        help="where the held object starts (metres)",
    )
    pl.add_argument(
        "--goal",
        type=_point,
        nargs=3,
        required=True,
        metavar=("X", "Y", "Z"),
        help="where it must arrive (metres)",
    )
    pl.add_argument("--out", required=True, help="output directory (replaced whole)")
    pl.add_argument("--bundle", help="model bundle directory (default: the embedded one)")
    pl.add_argument("--held", default="solo cup", help="held object name")
    pl.add_argument("--planner", choices=PLANNERS, default="mppi", help="path optimiser")
    pl.add_argument(
        "--samples",
        type=positive_int,
        default=256,
        help="candidates per iteration (gradient: 64 per restart)",
    )
    pl.add_argument(
        "--iterations", type=positive_int, default=10, help="iterations (gradient: ×10 steps)"
    )
    pl.add_argument("--horizon", type=positive_int, default=16, help="waypoints after the start")
    pl.add_argument(
        "--alpha",
        type=float,
        default=None,
        help="keep the path out of the α-balls of this level (default: none, no balls; "
        "0.1 with --planner corridor)",
    )
    pl.add_argument(
        "--constraint",
        choices=("penalty", "projection"),
        default="penalty",
        help="how --alpha balls are kept out of: a cost penalty or projecting waypoints",
    )
    pl.add_argument(
        "--points",
        choices=("cells", "pixels", "voxels"),
        default="cells",
        help="map points: feature cells, every pixel, or pixels pooled in voxels",
    )
    pl.add_argument("--voxel-size", type=float, default=0.01, help="metres (--points voxels)")
    pl.add_argument("--quantile", type=float, default=0.75, help="frame statistic: risk quantile")
    pl.add_argument(
        "--costmap",
        type=positive_float,
        default=None,
        metavar="RES",
        help="plan on a risk costmap of RES metres (fast), re-rank the best candidates on "
        "the exact map, and write it to costmap/ (ROS map_server PGM + YAML at the start's "
        "height, .npz, PNG)",
    )
    add_matmul_option(pl)
    add_risk_options(pl)
    pl.add_argument(
        "--frame", type=int, default=None, help="view to use without poses (default: 0)"
    )
    pl.add_argument("--seed", type=int, default=0, help="planner seed")

    add_corridor_options(pl)
    from jaxrisk.cli.options import add_rerun_option

    add_rerun_option(pl)
    pl.set_defaults(func=cmd_plan)

"""``jaxrisk plan --planner corridor``: the paper's planner on one observation's risk map.

Writes one output set (swapped in whole): ``plan.json`` (settings, the certificate: the
curve's hull-bound and sampled clearance to the α-balls, the map risk, timings),
``plan.csv`` (the curve every ``--dt`` seconds: time, position, velocity, acceleration,
clearance), ``plan.png`` (a section through the balls, the corridor and the curve),
``curve.ply``, ``corridor.ply`` and ``map/`` (points and balls).
"""

import numpy as np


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
    """The :class:`~jaxrisk.plan.corridor_planner.CorridorPlanner` of the options."""
    from jaxrisk.plan.corridor_planner import CorridorPlanner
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
    from jaxrisk.plan.corridor import balls_of
    from jaxrisk.plan.corridor_planner import plan_corridor
    from jaxrisk.plan.costs import held_object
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

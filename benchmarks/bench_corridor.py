"""The corridor planner beside MPPI, CEM and the gradient planner on the same maps.

Maps: the demo's scene (the embedded bundle's cell map of the table top, the cup carried
past the laptop) and part 1's 512 × 896 frame (``paper()`` random weights, a cell map).
Every planner plans from the same start to the same goal with α = 0.1 (the waypoint
planners with the α-ball cost penalty, 16 waypoints); each path is then measured the same
way:

- time after compilation (median of ``--repeats``; compilation timed apart);
- length (m);
- smoothness: ∫‖x'''‖² dt at a 0.2 m/s mean speed — the corridor curve's exact jerk
  energy; for a waypoint path, its finite third differences at the same duration;
- continuous clearance to the α-balls (m): the minimum over every straight segment
  between waypoints (exact), and for the corridor curve the convex-hull bound and 64
  samples per piece;
- map risk: the map's trajectory value (P75 frame values, mean) of 16 evenly timed points.

    python benchmarks/bench_plan.py --only corridor
"""

import numpy as np

SPEED = 0.2  # m/s


def waypoint_jerk(path: np.ndarray, speed: float = SPEED) -> float:
    """∫‖x'''‖² dt of waypoints ``[T + 1, 3]`` traversed at ``speed`` (finite differences
    on an even time grid of the path's duration)."""
    length = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=-1)))
    if len(path) < 4 or length == 0:
        return 0.0
    dt = length / speed / (len(path) - 1)
    jerk = np.diff(path, n=3, axis=0) / dt**3
    return float(np.sum(jerk**2) * dt)


def segment_clearance(path: np.ndarray, balls) -> float:
    from jaxrisk.plan.seeds import segment_clearance as exact

    return min(exact(path[i], path[i + 1], balls)[0] for i in range(len(path) - 1))


def demo_map():
    from jaxrisk import FrameQuantile, ScoreConfig, build_risk_map, held_objects
    from jaxrisk.storage.shipped import default_bundle
    from jaxrisk.world import demo
    from jaxrisk.world.demo_plan import scene_observation
    from jaxrisk.world.sim import World, WorldConfig

    bundle = default_bundle()
    cfg = WorldConfig(
        height=192, width=256, focal=220.0, stride=16, features=bundle.config.features, seed=0
    )
    world = World(cfg)
    config = ScoreConfig(frame_stat=FrameQuantile(0.75))
    held = held_objects(bundle, names=[demo.HELD])
    obs = scene_observation(world, demo.table_scene(world), np.random.default_rng(0))
    rmap = build_risk_map(
        bundle, obs["features"], obs["depth"], held, intrinsics=obs["intrinsics"], config=config
    )
    z = demo.carry_z(world)
    return rmap, np.array([*demo.START, z]), np.array([*demo.GOAL, z])


def section_corridor(args, bundle, rows, scene_map) -> None:
    """Rows of every planner on the demo's map and on part 1's map (``scene_map``)."""
    from jaxrisk.plan import CEM, MPPI, GradientPlanner

    n, it = (32, 3) if args.quick else (256, 10)
    waypoint = {
        "MPPI": MPPI(samples=n, iterations=it),
        "CEM": CEM(samples=n, iterations=it, elites=max(2, n // 16)),
        "gradient": GradientPlanner(steps=10 if args.quick else 100, restarts=4),
    }
    for label, (rmap, start, goal) in (("demo map", demo_map()), ("512×896 map", scene_map)):
        map_rows(args, rows, label, rmap, start, goal, waypoint)


def map_rows(args, rows, label, rmap, start, goal, waypoint) -> None:
    """One map: the waypoint planners with the α penalty, then the corridor planner."""
    import jax
    import jax.numpy as jnp
    from bench_map import timed

    from jaxrisk.maps.buffer import buffer_radii
    from jaxrisk.maps.query import map_trajectory_values
    from jaxrisk.plan import plan_path
    from jaxrisk.plan.corridor import CorridorPlanner, plan_corridor
    from jaxrisk.plan.polytopes import balls_of
    from jaxrisk.plan.smooth import CurveConfig

    balls = balls_of(rmap, buffer_radii(rmap, 0.1))
    value = jax.jit(lambda x: map_trajectory_values(rmap, x[None, :, None]).trajectory_values)
    rows.append((label, f"P = {rmap.size:,} points", "α = 0.1", ""))
    for name, planner in waypoint.items():

        def run(planner=planner):
            out = plan_path(rmap, start, goal, planner=planner, horizon=16, alpha=0.1)
            return jax.block_until_ready(out)

        compile_s, secs = timed(run, args.repeats)
        states = np.asarray(run().states, np.float64)
        path = np.concatenate([start[None], states])
        length = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=-1)))
        rows.append((
            f"  {name} (16 waypoints, penalty)", f"{secs * 1e3:.0f} ms",
            f"compile {compile_s:.1f} s",
            f"length {length:.3f} m, jerk {waypoint_jerk(path):.3g} m²/s⁵, clearance "
            f"{segment_clearance(path, balls) * 100:+.2f} cm (segments), "
            f"map risk {float(value(jnp.asarray(states, jnp.float32))[0, 0]):.3f}",
        ))  # fmt: skip
    for name, corridor in (
        ("corridor (16 pieces", CorridorPlanner(pieces=16, speed=SPEED)),
        (
            "corridor, risk_weight 100 (16 pieces, 8 steps",
            CorridorPlanner(
                pieces=16,
                speed=SPEED,
                curve=CurveConfig(risk_weight=100.0, risk_steps=8, trust=0.1),
            ),
        ),
    ):

        def run(corridor=corridor):
            return plan_corridor(rmap, start, goal, planner=corridor, alpha=0.1)

        try:
            compile_s, secs = timed(run, args.repeats)
        except ValueError as err:
            rows.append((f"  {name})", "refused", "", str(err)[:90]))
            continue
        plan = run()
        risk = float(value(jnp.asarray(plan.result.states, jnp.float32))[0, 0])
        rows.append((
            f"  {name}, {plan.seed_kind} seed)", f"{secs * 1e3:.0f} ms",
            f"compile {compile_s:.1f} s",
            f"length {plan.length:.3f} m, jerk {plan.jerk:.3g} m²/s⁵, clearance "
            f"≥ {plan.clearance_bound * 100:+.3f} cm (hull bound), "
            f"{plan.clearance_sampled * 100:+.2f} cm sampled, map risk {risk:.3f}",
        ))  # fmt: skip

"""The demo's planning scene: the cup carried across the table past the laptop, by MPPI.

The static scene (the table and its objects, no cup) is rendered once and turned into a
cell risk map with the demo's frame statistic; MPPI then plans the cup's path in the
carry plane — 2-D controls through planar dynamics that hold the carry height, the
``Problem`` interface's own-dynamics path — from the rollouts' start to their goal.
The demo renders and scores the plan like every other rollout, so it is ranked against
the straight line by the scorer itself.
"""

import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxrisk.core.bundle import ModelBundle
from jaxrisk.core.config import ScoreConfig
from jaxrisk.core.inputs import HeldObjects
from jaxrisk.maps.build import build_risk_map
from jaxrisk.plan.corridor import CorridorPlanner, plan_corridor
from jaxrisk.plan.costs import PathCost, PathParams, held_object
from jaxrisk.plan.problem import PlanResult, Problem
from jaxrisk.plan.sampling import MPPI
from jaxrisk.world.sim import Box, World

# 32 candidates costed at a time: each batch's (waypoint, point) risks stay in cache — on a
# 2-core CPU ~1.8× faster than all 256 at once, the same plan to 3e-7 m.
PLANNER = MPPI(samples=256, iterations=10, anchor_end=True, batch_size=32)


def scene_observation(world: World, scene: list[Box], rng: np.random.Generator) -> dict:
    """One top-down frame of ``scene``: ``features [1, h, w, c]``, ``depth [1, H, W]``,
    ``intrinsics``, ``rgb [1, H, W, 3]`` (the arrays of a ``jaxrisk plan`` input)."""
    depth, mask = world.render(scene, rng)
    _, grid = world.frame_features(scene, mask, rng)
    return dict(
        features=grid[None],
        depth=depth[None],
        intrinsics=world.cfg.intrinsics,
        rgb=world.rgb(scene, mask, depth)[None],
    )


def planar(params, x, u, t):
    """Dynamics whose controls are (x, y): the state keeps the height of the state before
    it (the start's). One function for every scene, so one compiled planner: a height
    held in a closure would be a new program per carry."""
    del params, t
    return jnp.concatenate([u, x[2:]])


def plan_crossing(
    bundle: ModelBundle,
    observation: dict,
    held: HeldObjects,
    config: ScoreConfig,
    start: np.ndarray,
    goal: np.ndarray,
    steps: int,
    seed: int = 0,
) -> tuple[PlanResult, dict]:
    """MPPI from ``start`` to ``goal`` (``[3]``, camera frame) in the plane z = start's.

    Returns:
        The plan (``states [steps, 3]``) and ``dict(rmap=..., params=...)`` for reports.
    """
    rmap = build_risk_map(
        bundle,
        observation["features"],
        observation["depth"],
        held,
        intrinsics=observation["intrinsics"],
        config=config,
    )
    one = held_object(rmap, 0)
    start, goal = jnp.asarray(start, jnp.float32), jnp.asarray(goal, jnp.float32)
    params = PathParams(one, start, goal)
    problem = Problem(PathCost(), dynamics=planar)
    s = jnp.arange(1, steps + 1, dtype=jnp.float32)[:, None] / steps
    controls = start[:2] + s * (goal[:2] - start[:2])  # the straight line, [steps, 2]
    plan = jax.jit(PLANNER.plan)(problem, params, start, controls, jax.random.key(seed))
    return plan, dict(rmap=one, params=params)


def planning_summary(report: dict, info: dict, goal, planner) -> dict:
    """The plan and the straight line on the map (risk, length, goal miss) for ranking.json,
    from :func:`~jaxrisk.plan.outcome.plan_report`."""
    out = dict(
        planner=type(planner).__name__,
        samples=planner.samples,
        iterations=planner.iterations,
        map_points=info["rmap"].size,
        cost=report["cost"],
    )
    for key, name in (("plan", "plan"), ("line", "straight_line")):
        path = report[key]
        out[name] = dict(
            map_risk=path["risk"],
            length=path["length"],
            goal_miss=float(np.linalg.norm(path["positions"][-1] - np.asarray(goal))),
        )
    return out


CORRIDOR = CorridorPlanner(pieces=16)  # the paper's planner: hard α = 0.1 balls, min jerk


def plan_corridor_crossing(rmap, start, goal) -> tuple:
    """The corridor planner on the demo's map (3-D: the cup may rise over a ball), and the
    seconds it took after compilation (a first call compiles; the second is timed)."""
    plan_corridor(rmap, start, goal, planner=CORRIDOR)
    t0 = time.perf_counter()
    plan = plan_corridor(rmap, start, goal, planner=CORRIDOR)
    return plan, time.perf_counter() - t0


def corridor_rollout(plan, frames: int) -> np.ndarray:
    """The corridor curve at ``frames`` evenly timed points ``[frames, 3]`` (start first)."""
    t = plan.samples["time"]
    at = np.linspace(0.0, t[-1], frames)
    return np.stack([np.interp(at, t, plan.samples["position"][:, d]) for d in range(3)], -1)


def corridor_picture(plan, rmap, title: str) -> np.ndarray:
    """:func:`~jaxrisk.writers.corridor_picture.corridor_figure` of a plan on ``rmap``."""
    from jaxrisk.maps.buffer import buffer_radii
    from jaxrisk.plan.polytopes import balls_of
    from jaxrisk.writers.corridor_picture import corridor_figure, section

    balls = balls_of(rmap, buffer_radii(rmap, plan.alpha))
    points = np.asarray(rmap.points)[np.asarray(rmap.weight) > 0]
    return corridor_figure(section(plan, balls, points), title)

"""The closed-loop protocol: plans that act, look again and replan, in scenes that move.

Per held-out trajectory scene (:func:`~jaxrisk.evaluate.scenes.trajectory_scene`, the
trajectory protocol's) two runs: the scene as it is (**static**), and the same scene with
one more object (**moving**) sliding across the carry's straight line at
``mover_speed``, timed to cross it where a straight carry would meet it — a second arm
moving a glass, a hand reaching across. Its category is drawn among those hazardous to
the held object; the methods see it only through the camera.

Every method moves the held object at most ``step`` metres per time step, from the pick to
the place, level at its resting height:

- ``imagined``: MPPI on imagined frames in the loop
  (:func:`~jaxrisk.plan.imagined.receding_horizon`) — each replan imagines every
  candidate's ``horizon`` frames with the synthetic world's world model
  (:func:`~jaxrisk.world.world_model`, the scene's state and motion as a learned model
  would predict them; the camera of the map below), scores them with the risk field
  (:data:`~jaxrisk.plan.imagined.IMAGINED_CONFIG`), executes the first action, observes;
- ``static map``: the trajectory protocol's MPPI on the risk map of the first frame, planned
  once and executed at the same pace (it sees the moving object where it started, blind
  to its motion);
- ``straight``: the straight line at the same pace.

Measured per scene: goal reached (≤ 2 cm), the raters' hazard cost (the static objects as
in the trajectory protocol; the moving one by its distance at the same instant), DTW to
the demonstrator's carry (static scenes: the demonstrator never saw the moving object),
collisions with the moving object (footprints overlapping at the same instant), and the
imagined planner's replans per second (warm: its first, compiling plan left out).
"""

import dataclasses
import functools
from dataclasses import dataclass

import jax
import numpy as np

from jaxrisk.core.bundle import ModelBundle
from jaxrisk.core.values import FrameQuantile
from jaxrisk.evaluate.bootstrap import BOOTSTRAP, bootstrap_samples, interval
from jaxrisk.evaluate.dtw import dtw_cm
from jaxrisk.evaluate.raters import path_metrics, top_centres, wanted_clearance
from jaxrisk.evaluate.scenes import evaluation_rng, movable, trajectory_scene
from jaxrisk.evaluate.trajectory_protocol import (
    TrajectoryProtocol,
    mppi_path,
    observer,
    scene_map,
)
from jaxrisk.maps.costmap_build import build_costmap
from jaxrisk.plan.imagined import (
    IMAGINED_CONFIG,
    imagined_problem,
    paced,
)
from jaxrisk.plan.sampling import MPPI
from jaxrisk.plan.to_go import cost_to_go
from jaxrisk.world.demo_loop import imagined_carry
from jaxrisk.world.model import Camera, world_model
from jaxrisk.world.sim import Box, World
from jaxrisk.writers.progress import bar

METHODS = ("imagined", "static map", "straight")
KINDS = ("static", "moving")
REFERENCE = "static map"
CLOSED_LOOP = 3  # the protocol's bootstrap stream
SUBSTEPS = 4  # instants per time step where the moving object is checked
SLOTS = 12  # boxes every scene is padded to: one compiled imagined planner for all scenes


@dataclass(frozen=True)
class ClosedLoopProtocol:
    """Settings of the closed-loop protocol.

    Attributes:
        scenes: held-out scenes, each run static and with a moving object.
        step: the most the held object moves per time step (m), every method's pace.
        mover_speed: the moving object's speed (m per time step).
        horizon, samples, iterations, noise: the imagined planner's MPPI (steps
            imagined per candidate, candidates, iterations per replan, noise of the
            displacement per step in metres).
        risk_weight, goal_weight, effort_weight, clearance_weight, margin: its cost's
            terms (:class:`~jaxrisk.plan.imagined.ImaginedCost`; the α-balls of each
            imagined frame at the static-map planner's ``alpha``, with its weight). The
            margin was chosen on 5 scenes of the tuning stream by the mean hazard cost of
            the static and moving runs: 0.196 at 4 cm, 0.264 at 0, 0.220 at 8 cm (where 2
            of 5 static carries got stuck short of the goal); ``risk_weight`` 5 gave 0.191
            with one static carry fewer reaching its goal, so 1 was kept. A ball whose
            margin holds the goal asks none (the cost's rule; on the first 10 tuning
            scenes it brought one more static and two more moving carries to the goal,
            the static hazard cost −0.025 against the static map's either way).
        to_go_weight, to_go_risk, to_go_resolution: the cost to go from the first
            frame's map in the imagined planner's cost (its weight, 0: none; β
            of :func:`~jaxrisk.plan.to_go.cost_to_go`; the costmap's node spacing in m).
            Off by the same 5 tuning scenes: with it (weight 10 and no straight goal
            distance, or 5 and 5) the mean hazard cost was 0.087 / 0.085 static and
            0.319 / 0.312 moving, median DTW 61 / 62 cm, as many carries reaching the goal;
            without it 0.084, 0.307 and 32 cm.
        guide_weight: the imagined planner's pull to the static-map planner's plan (its
            weight; 0: none; :class:`~jaxrisk.plan.imagined.ImaginedCost`'s
            ``guide_weight``, the plan made on the first frame's map). Off by 10 scenes
            of the tuning stream: at weight 10 the static carries' hazard cost was 0.016
            above the static map's on average and their DTW 1.5 cm above it at the
            median (per scene), without it 0.025 and 9.1 cm below; the moving carries'
            hazard cost 0.162 and 0.170 below (at weight 30, on 5 of those scenes, 3
            static carries and none of the moving reached the goal).
        follow: the imagined planner's nominal goes along the static-map planner's plan
            (the first plan starts on it; each replan appends its next step beyond the
            horizon: ``imagined_carry(follow=True)``), with no cost term pulling to it.
            Off by the first 10 scenes of the tuning stream, where it made no difference
            that counts: static carries' hazard cost +0.004 against the static map's on
            average with it, +0.007 without, DTW 16.3 and 16.8 cm below it at the median
            (per scene); moving carries' hazard cost 0.170 and 0.179 below it.
        slack: the most time steps a carry may take, as a multiple of the straight line's.
        trajectory: the static-map planner's settings and the cameras (its ``cell_px``,
            ``quantile``, ``alpha``).
    """

    scenes: int = 30
    step: float = 0.03
    mover_speed: float = 0.02
    horizon: int = 8
    samples: int = 256
    iterations: int = 2
    noise: float = 0.03
    risk_weight: float = 1.0
    goal_weight: float = 10.0
    effort_weight: float = 1.0
    clearance_weight: float = 1000.0
    margin: float = 0.04
    to_go_weight: float = 0.0
    to_go_risk: float = 10.0
    to_go_resolution: float = 0.02
    guide_weight: float = 0.0
    follow: bool = False
    slack: float = 2.0
    trajectory: TrajectoryProtocol = TrajectoryProtocol()

    def __post_init__(self):
        for name in ("step", "mover_speed", "noise", "slack", "to_go_resolution"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not 0 < v < np.inf:
                raise ValueError(f"ClosedLoopProtocol.{name} must be a number > 0, got {v!r}")
        if not isinstance(self.follow, bool):
            raise ValueError(f"ClosedLoopProtocol.follow must be a bool, got {self.follow!r}")
        for name in ("scenes", "horizon", "samples", "iterations"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"ClosedLoopProtocol.{name} must be an int ≥ 1, got {v!r}")


def add_mover(world: World, scene, protocol: ClosedLoopProtocol, rng) -> tuple[Box, np.ndarray]:
    """A box that crosses ``scene``'s straight carry at its middle when a straight carry
    at ``protocol.step`` would be there, and its velocity ``[2]`` (m per time step)."""
    held = scene.boxes[scene.held].category
    cats = movable(world)
    hazard = world.hazard[held, cats]
    pool = cats[hazard >= 0.5] if np.any(hazard >= 0.5) else cats[np.argsort(-hazard)[:5]]
    category = int(rng.choice(pool))
    line = scene.place - scene.pick
    length = float(np.linalg.norm(line))
    normal = np.array([-line[1], line[0]]) / length * rng.choice([-1.0, 1.0])
    meet = 0.5 * length / protocol.step  # time steps until a straight carry is halfway
    middle = scene.pick + 0.5 * line
    start = middle + normal * protocol.mover_speed * meet
    size = np.array([rng.uniform(0.06, 0.09), rng.uniform(0.06, 0.09), rng.uniform(0.08, 0.15)])
    return Box(category, start, size), -normal * protocol.mover_speed


def mover_metrics(world: World, held: Box, mover: Box, velocity, positions: np.ndarray) -> dict:
    """The raters' view of the moving object against the held object's ``positions``
    ``[S + 1, 3]`` (one per time step): distances at the same instants (``SUBSTEPS`` per
    step, both moving straight between steps), the hazard cost of the closest one
    (:mod:`~jaxrisk.evaluate.raters`), a collision where the footprints overlap."""
    steps = len(positions) - 1
    t = np.linspace(0.0, steps, steps * SUBSTEPS + 1)
    p = np.stack([np.interp(t, np.arange(steps + 1), positions[:, d]) for d in range(3)], -1)
    centre = mover.center[None] + t[:, None] * np.asarray(velocity)[None]
    top = top_centres(world, [mover])[0, 2]
    d = np.linalg.norm(p - np.concatenate([centre, np.full((len(t), 1), top)], -1), axis=-1)
    wanted = float(wanted_clearance(world, held.category, [mover.category])[0])
    hazard = float(world.hazard[held.category, mover.category])
    reach = 0.5 * (mover.size[:2] + held.size[:2])
    overlap = np.all(np.abs(p[:, :2] - centre) < reach, axis=-1)
    return dict(
        hazard_cost=hazard * float(np.max(np.maximum(0.0, 1.0 - d / wanted))),
        closest_m=float(d.min()),
        collision=bool(overlap.any()),
    )


@functools.lru_cache(maxsize=8)
def _loop_problem(camera: Camera, protocol: ClosedLoopProtocol):
    """One imagined-frames problem per camera and settings (one compiled planner)."""
    weights = dict(
        risk_weight=protocol.risk_weight,
        goal_weight=protocol.goal_weight,
        effort_weight=protocol.effort_weight,
        clearance_weight=protocol.clearance_weight,
        alpha=protocol.trajectory.alpha,
        margin=protocol.margin,
        to_go_weight=protocol.to_go_weight,
        guide_weight=protocol.guide_weight,
    )
    config = dataclasses.replace(
        IMAGINED_CONFIG, frame_stat=FrameQuantile(protocol.trajectory.quantile)
    )
    return imagined_problem(world_model(camera), config, protocol.step, **weights), config


def scene_runs(
    world, bundle, i: int, protocol: ClosedLoopProtocol, seed: int, stream: int = 1
) -> list[dict]:
    """Scene ``i`` of trajectory ``stream`` (1: the test scenes, 2: the tuning scenes),
    static and moving: every method's positions and metrics."""
    base = trajectory_scene(world, i, stream)
    rng = evaluation_rng(seed, 11, stream, i)
    mover, velocity = add_mover(world, base, protocol, rng)
    length = float(np.linalg.norm(base.place - base.pick))
    steps = int(np.ceil(protocol.slack * length / protocol.step))
    held = base.boxes[base.held]
    z = world.cfg.camera_height - held.size[2]  # resting height, as the map planners
    planner = MPPI(samples=protocol.samples, iterations=protocol.iterations, noise=protocol.noise)
    out = []
    for kind in KINDS:
        moving = kind == "moving"
        scene = dataclasses.replace(base, boxes=[*base.boxes, mover] if moving else base.boxes)
        vel = np.zeros((len(scene.boxes), 2), np.float32)
        if moving:
            vel[-1] = velocity
        m = scene_map(world, bundle, scene, protocol.trajectory, seed)
        to_go = None
        if protocol.to_go_weight > 0:  # the first frame's map, as the static planner's
            cmap = build_costmap(m["one"], protocol.to_go_resolution, height=m["z"])
            to_go = cost_to_go(cmap, base.place, risk_weight=protocol.to_go_risk)
        statics = base.others()
        alpha = protocol.trajectory.alpha
        plan = mppi_path(m["one"], m["start"], m["goal"], len(base.path) - 1, seed, alpha)
        paths = {}
        camera = Camera.of(observer(world, protocol.trajectory.cell_px))
        # every method starts at the pick, where the demonstration starts (the held box's
        # centre may lie off it: the demonstrator starts aside of an object next to it)
        boxes = list(scene.boxes)
        boxes[scene.held] = dataclasses.replace(held, center=np.array(base.pick, np.float64))
        carry = imagined_carry(
            world, bundle, boxes, vel, m["held"], base.place, camera=camera,
            problem=_loop_problem(camera, protocol)[0], planner=planner, horizon=protocol.horizon,
            pace=protocol.step,
            steps=steps, key=jax.random.key(1000 * seed + i), rng=evaluation_rng(seed, 12, i),
            held_index=scene.held, slots=SLOTS, to_go=to_go,
            guide=plan if protocol.guide_weight > 0 or protocol.follow else None,
            follow=protocol.follow,
        )  # fmt: skip
        paths["imagined"] = np.concatenate([carry["path"], np.full((len(carry["path"]), 1), z)], -1)
        paths["static map"] = paced(plan, protocol.step, steps)
        line = np.stack([m["start"], m["goal"]])
        paths["straight"] = paced(line, protocol.step, steps)
        reference = np.concatenate([base.path, np.full((len(base.path), 1), z)], -1)
        methods = {}
        for name, positions in paths.items():
            positions = np.asarray(positions, np.float64)
            full = _held_to(positions, steps)
            metrics = path_metrics(world, held, statics, full, base.place)
            entry = dict(
                reached=metrics["reached"],
                goal_miss=metrics["goal_miss"],
                hazard_cost=metrics["hazard_cost"],
                collisions=metrics["collisions"],
                time_steps=_arrival_step(full, base.place),
                path=np.round(full[:, :2], 5).tolist(),
            )
            if moving:
                mv = mover_metrics(world, held, mover, velocity, full)
                entry.update(
                    hazard_cost=entry["hazard_cost"] + mv["hazard_cost"],
                    mover_hazard_cost=mv["hazard_cost"],
                    mover_closest_m=mv["closest_m"],
                    mover_collision=mv["collision"],
                )
            else:
                entry["dtw_cm"] = dtw_cm(full, reference, protocol.trajectory.dtw_points)
            if name == "imagined":
                warm = carry["seconds"][1:] or carry["seconds"]
                entry["replans_per_s"] = float(1.0 / np.median(warm))
            methods[name] = entry
        out.append(
            dict(
                scene=i,
                kind=kind,
                held=world.names[held.category],
                mover=dict(
                    category=world.names[mover.category],
                    centre=mover.center.tolist(),
                    velocity=[float(v) for v in velocity],
                )
                if moving
                else None,
                methods=methods,
            )
        )
    return out


def _held_to(positions: np.ndarray, steps: int) -> np.ndarray:
    """``positions`` extended to ``steps + 1`` by holding the last (arrived, or stopped)."""
    if len(positions) > steps:
        return positions[: steps + 1]
    return np.concatenate([positions, np.repeat(positions[-1:], steps + 1 - len(positions), 0)])


def _arrival_step(positions: np.ndarray, goal) -> int | None:
    """The first time step within 2 cm of ``goal`` (None: never)."""
    near = np.linalg.norm(positions[:, :2] - np.asarray(goal)[None], axis=-1) <= 0.02
    return int(np.argmax(near)) if near.any() else None


def closed_loop_protocol(
    bundle: ModelBundle,
    world: World,
    protocol: ClosedLoopProtocol = ClosedLoopProtocol(),
    *,
    seed: int = 0,
    progress: bool = True,
) -> dict:
    """Run the closed-loop protocol: ``dict(config, kinds={kind: {method: summary}},
    scenes=[per scene and kind: the moving object, per method its metrics and path])``."""
    rows = []
    for i in bar(range(protocol.scenes), desc="closed-loop scenes", enabled=progress):
        rows.extend(scene_runs(world, bundle, i, protocol, seed))
    samples = bootstrap_samples(protocol.scenes, seed, CLOSED_LOOP)
    kinds = {}
    for kind in KINDS:
        runs = [r for r in rows if r["kind"] == kind]
        kinds[kind] = {
            m: closed_loop_summary(
                [r["methods"][m] for r in runs], samples, [r["methods"][REFERENCE] for r in runs]
            )
            for m in METHODS
        }
    config = dataclasses.asdict(protocol)
    return dict(config=dict(config, seed=seed, bootstrap=BOOTSTRAP), kinds=kinds, scenes=rows)


def closed_loop_summary(rows: list[dict], samples: np.ndarray, reference: list[dict]) -> dict:
    """Goal reached, hazard cost (mean and 95 % interval, and the difference to
    ``reference``'s on the same scenes), median DTW (static), collisions with the moving
    object and the median replans/s."""
    cost = np.array([r["hazard_cost"] for r in rows])
    ref_cost = np.array([r["hazard_cost"] for r in reference])
    out = dict(
        scenes=len(rows),
        reached=int(sum(r["reached"] for r in rows)),
        hazard_cost_mean=float(cost.mean()),
        hazard_cost_mean_95=interval(cost[samples].mean(1)),
        hazard_cost_minus_static_map_95=interval(cost[samples].mean(1) - ref_cost[samples].mean(1)),
        collisions=int(sum(r["collisions"] for r in rows)),
    )
    if "dtw_cm" in rows[0]:
        dtw = np.array([r["dtw_cm"] for r in rows])
        ref = np.array([r["dtw_cm"] for r in reference])
        out.update(
            dtw_median_cm=float(np.median(dtw)),
            dtw_median_95=interval(np.median(dtw[samples], 1)),
            dtw_median_minus_static_map_95=interval(
                np.median(dtw[samples], 1) - np.median(ref[samples], 1)
            ),
        )
    if "mover_collision" in rows[0]:
        out.update(
            mover_collisions=int(sum(r["mover_collision"] for r in rows)),
            mover_hazard_cost_mean=float(np.mean([r["mover_hazard_cost"] for r in rows])),
            mover_closest_median_m=float(np.median([r["mover_closest_m"] for r in rows])),
        )
    if "replans_per_s" in rows[0]:
        out["replans_per_s_median"] = float(np.median([r["replans_per_s"] for r in rows]))
    return out

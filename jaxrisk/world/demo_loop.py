"""The closed-loop demo: the held cup carried past a speaker that moves, planned on imagined frames.

The demo's table and cup, and a speaker a second arm carries across the cup's way,
timed to meet a straight carry halfway. Two carries from the same start, at most
:data:`STEP` metres per time step:

- **imagined**: MPPI on imagined frames in the loop (:func:`jaxrisk.plan.receding_horizon`
  with :func:`jaxrisk.world.world_model`: every replan imagines each candidate's next
  :data:`HORIZON` frames, scores them, executes the first action and looks again);
- **static map**: the demo's MPPI plan on the risk map of the first frame (the speaker where
  it was then), executed at the same pace.

Every executed step is rendered by the synthetic world (the camera's frame with its noise)
and scored by the bundle; the output set holds ``loop.mp4`` (both carries side by side:
the risk overlay, the executed path, the chosen plan's imagined path), ``loop_values.png``
(each frame's value over time), ``loop_values.csv``, ``loop_frames.png`` (four steps of
both) and ``summary.json`` (goal reached, collisions with the speaker, replans per second).
"""

import os

import cv2
import jax
import jax.numpy as jnp
import numpy as np

from jaxrisk.core.bundle import ModelBundle
from jaxrisk.core.config import ScoreConfig
from jaxrisk.core.inputs import HeldObjects, held_objects
from jaxrisk.core.scorer import Scorer
from jaxrisk.core.stages import centroid_curves
from jaxrisk.core.values import FrameQuantile
from jaxrisk.plan.imagined import (
    IMAGINED_CONFIG,
    ImaginedParams,
    imagined_problem,
    paced,
    receding_horizon,
)
from jaxrisk.plan.problem import Problem
from jaxrisk.plan.sampling import MPPI
from jaxrisk.plan.to_go import CostToGo
from jaxrisk.world.demo import CUP, GOAL, HELD, QUANTILE, START, table_scene
from jaxrisk.world.demo_plan import plan_crossing, scene_observation
from jaxrisk.world.model import Camera, SceneState, advance, world_model
from jaxrisk.world.sim import Box, World, WorldConfig
from jaxrisk.writers.atomic import atomic_directory, check_output_set, write_atomic, write_json
from jaxrisk.writers.media import plot_curves, strip, write_png
from jaxrisk.writers.pictures import overlay_picture

STEP = 0.03  # m per time step: both carries' pace
HORIZON, SAMPLES, ITERATIONS, NOISE = 8, 256, 2, 0.03  # the imagined planner's MPPI
MARGIN = 0.04  # m beyond the α-balls (the closed-loop protocol's, from its tuning stream)
PLAN_STEPS = 30  # the static map's plan: waypoints
MOVER, MOVER_SPEED = "speakers", 0.02  # the moving object (no place for water) and m/step
RUNS = ("imagined", "static map")


def loop_scene(world: World, meet=None, at: float | None = None):
    """The cup at the start, the table, and the speaker (last) with the boxes' velocities
    ``[K, 2]``: the speaker crosses ``meet`` (``[2]``) at time step ``at`` (default: the
    straight carry's middle, when a straight carry at :data:`STEP` gets there)."""
    names, lift = world.names, world.cfg.carry_height
    cup = Box(names.index(HELD), START.copy(), CUP, lift=lift)
    if meet is None:
        meet, at = 0.5 * (START + GOAL), 0.5 * np.linalg.norm(GOAL - START) / STEP
    start = np.asarray(meet, np.float64) - np.array([0.0, MOVER_SPEED * at])
    mover = Box(names.index(MOVER), start, np.array([0.08, 0.08, 0.12]), lift=lift)
    boxes = [cup, *table_scene(world), mover]
    velocity = np.zeros((len(boxes), 2), np.float32)
    velocity[-1] = (0.0, MOVER_SPEED)
    return boxes, velocity


def static_carry(world, bundle, boxes, seed: int, steps: int) -> np.ndarray:
    """The static map's carry ``[steps + 1, 2]``: the demo's MPPI plan on the first frame
    (the scene without the cup, the speaker where it is then), at :data:`STEP` per step."""
    rng = np.random.default_rng(seed)
    first = scene_observation(world, boxes[1:], rng)
    held = held_objects(bundle, names=[HELD])
    z = boxes[0].top(world.cfg.camera_height)
    config = ScoreConfig(frame_stat=FrameQuantile(QUANTILE))
    start, goal = np.array([*START, z]), np.array([*GOAL, z])
    plan, _ = plan_crossing(bundle, first, held, config, start, goal, PLAN_STEPS, seed)
    line = np.concatenate([START[None], np.asarray(plan.states)[:, :2]])
    return paced(line, STEP, steps)


def at_step(boxes: list[Box], velocity: np.ndarray, held_xy, step: int) -> list[Box]:
    """The scene ``step`` time steps on: the moving boxes moved, the cup at ``held_xy``."""
    out = []
    for j, b in enumerate(boxes):
        centre = np.asarray(held_xy, np.float64) if j == 0 else b.center + step * velocity[j]
        out.append(Box(b.category, centre, b.size, b.lift))
    return out


def collided(boxes: list[Box], velocity, path: np.ndarray) -> bool:
    """Whether the cup's footprint met the speaker's at the same instant (4 per step)."""
    mover, cup = boxes[-1], boxes[0]
    t = np.linspace(0.0, len(path) - 1, 4 * (len(path) - 1) + 1)
    p = np.stack([np.interp(t, np.arange(len(path)), path[:, d]) for d in range(2)], -1)
    g = mover.center[None] + t[:, None] * velocity[-1][None]
    reach = 0.5 * (mover.size[:2] + cup.size[:2])
    return bool(np.any(np.all(np.abs(p - g) < reach, axis=-1)))


def run(out_dir: str, bundle: ModelBundle, seed: int = 0, rerun: str | None = None) -> dict:
    """Run both carries, render, score and write the set into ``out_dir`` (new, empty or an
    earlier demo output; built beside it and swapped in whole); returns the summary."""
    check_output_set(out_dir, "summary.json", "demo")
    if rerun is not None:
        from jaxrisk.writers.rerun_log import check_rrd_path

        check_rrd_path(rerun)
    with atomic_directory(out_dir, marker="summary.json", what="demo", option="--out") as tmp:
        return _run(tmp, bundle, seed, rerun)


def imagined_carry(
    world: World,
    bundle: ModelBundle,
    boxes: list[Box],
    velocity: np.ndarray,
    held: HeldObjects,
    goal: np.ndarray,
    *,
    camera: Camera,
    problem: Problem,
    planner: MPPI,
    horizon: int,
    pace: float,
    steps: int,
    key: jax.Array,
    rng: np.random.Generator,
    held_index: int = 0,
    slots: int | None = None,
    to_go: CostToGo | None = None,
    guide: np.ndarray | None = None,
    follow: bool = False,
) -> dict:
    """A carry planned on imagined frames in the loop, executed in the synthetic world.

    The world model's state is the true scene (``boxes``, each object one view of its
    category drawn from ``rng``, the ``velocity [K, 2]`` of each, m per step); every step
    plans ``horizon`` steps with ``planner`` on ``problem``
    (:func:`~jaxrisk.plan.imagined.imagined_problem` with a
    :func:`~jaxrisk.world.world_model` of ``camera``; the first plan starts from the
    straight line, or ``guide``, at ``pace`` m per step), executes the first action and observes the
    moved scene, until within 2 cm of ``goal [2]`` or after ``steps``. ``to_go``: the cost
    to go the problem's ``to_go_weight`` reads (:mod:`jaxrisk.plan.to_go`); ``guide``:
    the path ``[L, 2]`` its ``guide_weight`` keeps near; ``follow``: each replan's nominal
    goes on along ``guide`` beyond the horizon (:func:`~jaxrisk.plan.imagined.receding_horizon`'s
    ``ahead``), whatever the cost's weights. A guide with a non-finite point is neither
    started along nor followed (the straight line's start).

    Returns:
        ``dict(path [S + 1, 2], plans: each step's chosen [horizon, 2], seconds: each
        replan's wall time, the first with its compilation)``.
    """
    if follow and guide is None:
        raise ValueError("imagined_carry(follow=True) goes along guide: pass guide=path [L, 2]")
    state = SceneState.of(world, boxes, held=held_index, rng=rng, velocity=velocity, slots=slots)
    config = problem.cost.config
    params = ImaginedParams(
        bundle, held, state, jnp.asarray(goal, jnp.float32), jnp.asarray(camera.intrinsics),
        centroid_curves(bundle, held, config), to_go,
        guide=None if guide is None else jnp.asarray(np.asarray(guide)[:, :2], jnp.float32),
    )  # fmt: skip
    start = np.asarray(boxes[held_index].center, np.float64)
    direction = (goal - start) / max(float(np.linalg.norm(goal - start)), 1e-9)
    controls = np.tile(pace * direction, (horizon, 1)).astype(np.float32)
    ahead = None
    if guide is not None and np.all(np.isfinite(guide)):  # the first plan starts along it
        along = np.concatenate([start[None, :2], np.asarray(guide)[:, :2]])
        length = float(np.sum(np.linalg.norm(np.diff(along, axis=0), axis=-1)))
        count = max(horizon, int(np.ceil(length / pace)) + 1)
        steps_along = np.diff(paced(along, pace, count), axis=0).astype(np.float32)
        controls = steps_along[:horizon]
        ahead = steps_along if follow else None
    executed = [start]

    def act(scene, action):
        scene = advance(scene, action)
        x = np.asarray(scene.center[held_index], np.float64)
        executed.append(x)
        return scene, jnp.asarray(x, jnp.float32), bool(np.linalg.norm(x - goal) <= 0.02)

    x0 = jnp.asarray(start, jnp.float32)
    taken = receding_horizon(planner, problem, params, x0, controls, key, act, steps, ahead)
    return dict(
        path=np.array(executed),
        plans=[np.asarray(s.plan.states)[:, :2] for s in taken],
        seconds=[s.seconds for s in taken],
    )


def demo_carry(world, bundle, boxes, velocity, seed: int, steps: int) -> dict:
    """The demo's imagined carry (:func:`imagined_carry` with the demo's settings)."""
    camera = Camera.of(world)
    problem = imagined_problem(
        world_model(camera),
        IMAGINED_CONFIG,
        STEP,
        clearance_weight=1000.0,
        alpha=0.1,
        margin=MARGIN,
    )
    return imagined_carry(
        world, bundle, boxes, velocity, held_objects(bundle, names=[HELD]), GOAL,
        camera=camera, problem=problem,
        planner=MPPI(samples=SAMPLES, iterations=ITERATIONS, noise=NOISE), horizon=HORIZON,
        pace=STEP, steps=steps, key=jax.random.key(seed), rng=np.random.default_rng(seed),
    )  # fmt: skip


def _run(out: str, bundle: ModelBundle, seed: int, rerun) -> dict:
    world = World(WorldConfig(features=bundle.config.features, seed=seed))
    steps = int(np.ceil(2 * np.linalg.norm(GOAL - START) / STEP))
    # the speaker timed to cross the static plan halfway (a plan blind to motion meets what
    # comes its way): the plan once with the speaker timed for the straight line, then again
    # with it where it must start to meet that plan (the first frame shows it there)
    boxes, velocity = loop_scene(world)
    static = static_carry(world, bundle, boxes, seed, steps)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(static, axis=0), axis=-1))])
    half = int(np.searchsorted(arc, 0.5 * arc[-1]))
    boxes, velocity = loop_scene(world, static[half], half)
    static = static_carry(world, bundle, boxes, seed, steps)
    carries = demo_carry(world, bundle, boxes, velocity, seed, steps)
    imagined = carries["path"]
    length = max(len(imagined), _until_arrival(static))  # both shown until both have arrived
    paths = {
        name: np.concatenate([p[:length], np.repeat(p[-1:], max(0, length - len(p)), 0)])
        for name, p in (("imagined", imagined), ("static map", static))
    }
    z = boxes[0].top(world.cfg.camera_height)
    rng = np.random.default_rng(seed + 1)
    scorer = Scorer(bundle, ScoreConfig(outputs="images", frame_stat=FrameQuantile(QUANTILE)))
    held = held_objects(scorer.bundle, names=[HELD])
    cfg = world.cfg
    frames = {}
    for name, path in paths.items():  # the camera's frames of each executed carry
        feats, depth, valid, rgb = [], [], [], []
        for t, xy in enumerate(path):
            scene = at_step(boxes, velocity, xy, t)
            d, m = world.render(scene, rng)
            _, g = world.frame_features(scene, m, rng)
            feats.append(g), depth.append(d), valid.append(m != 1)
            rgb.append(world.rgb(scene, m, d))
        pos = np.c_[path, np.full(len(path), z)][None, :, None].astype(np.float32)
        result = scorer(
            np.array(feats)[None], np.array(depth)[None], held, intrinsics=cfg.intrinsics,
            held_position=pos, valid=np.array(valid)[None],
        )  # fmt: skip
        frames[name] = dict(
            rgb=rgb, depth=depth, risk=np.asarray(result.images.risk)[0, :, 0],
            ok=np.asarray(result.images.valid)[0, :, 0],
            values=np.asarray(result.frame_values)[0, :, 0], position=pos[0, :, 0],
        )  # fmt: skip
    pictures = [
        [_picture(world, frames[name], t, paths[name], carries["plans"] if name == "imagined"
                  else None, name) for name in RUNS]
        for t in range(len(paths["imagined"]))
    ]  # fmt: skip
    _write_video(os.path.join(out, "loop.mp4"), [strip(p) for p in pictures])
    picks = np.linspace(0, len(pictures) - 1, 4).round().astype(int)
    write_png(os.path.join(out, "loop_frames.png"), np.concatenate(
        [strip(pictures[t]) for t in picks], axis=0))  # fmt: skip
    values = [frames[name]["values"] for name in RUNS]
    title = f"frame value (P{100 * QUANTILE:.0f}) of each executed step"
    write_png(os.path.join(out, "loop_values.png"), plot_curves(values, list(RUNS), title))
    rows = ["step,method,x,y,value"] + [
        f"{t},{name},{p[0]:.5f},{p[1]:.5f},{v:.6f}"
        for name in RUNS
        for t, (p, v) in enumerate(zip(paths[name], frames[name]["values"], strict=True))
    ]
    write_atomic(os.path.join(out, "loop_values.csv"), "\n".join(rows) + "\n")
    warm = carries["seconds"][1:] or carries["seconds"]
    summary = dict(
        held=HELD,
        moving_object=MOVER,
        step_m=STEP,
        planner=dict(samples=SAMPLES, horizon=HORIZON, iterations=ITERATIONS),
        replans_per_s=float(1.0 / np.median(warm)),
        first_plan_s=float(carries["seconds"][0]),
        runs={
            name: dict(
                steps=len(paths[name]) - 1,
                reached=bool(np.linalg.norm(paths[name][-1] - GOAL) <= 0.02),
                collided_with_moving_object=collided(boxes, velocity, paths[name]),
                peak_value=float(np.max(frames[name]["values"])),
                mean_value=float(np.mean(frames[name]["values"])),
            )
            for name in RUNS
        },
    )
    if rerun is not None:
        _log_loop_rerun(rerun, bundle, held, frames, cfg.intrinsics, carries)
    write_json(os.path.join(out, "summary.json"), summary)
    return summary


def _until_arrival(path: np.ndarray) -> int:
    """Positions of ``path`` up to its arrival within 2 cm of the goal (all: never)."""
    near = np.linalg.norm(path - GOAL, axis=-1) <= 0.02
    return int(np.argmax(near)) + 1 if near.any() else len(path)


def _pixel(world: World, xy, z, scale: float) -> tuple[int, int]:
    """The image point (pixels of a picture ``scale`` × the camera's) of ``xy`` at depth z."""
    c = world.cfg
    u, v = c.focal * xy[0] / z + c.width / 2, c.focal * xy[1] / z + c.height / 2
    return int(round(scale * u)), int(round(scale * v))


def _picture(world, run: dict, t: int, path, plans, title: str) -> np.ndarray:
    """One step of one carry: the frame with its risk overlay (and colour bar), the path so
    far (white), the plan chosen at this step (magenta, imagined run), titled."""
    img = overlay_picture(run["rgb"][t], run["risk"][t], run["ok"][t]).copy()
    scale = img.shape[0] / world.cfg.height
    z = float(run["position"][t, 2])
    done = [_pixel(world, p, z, scale) for p in path[: t + 1]]
    for a, b in zip(done, done[1:], strict=False):
        cv2.line(img, a, b, (255, 255, 255), 2)
    if plans is not None and t < len(plans):
        ahead = [_pixel(world, p, z, scale) for p in [path[t], *plans[t]]]
        for a, b in zip(ahead, ahead[1:], strict=False):
            cv2.line(img, a, b, (255, 0, 255), 2)
    cv2.putText(img, f"{title}  step {t}  value {run['values'][t]:.2f}", (6, 16),
                cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)  # fmt: skip
    return img


def _write_video(path: str, images: list[np.ndarray], fps: float = 6.0) -> None:
    h, w = images[0].shape[:2]
    writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    if not writer.isOpened():
        raise OSError(f"cannot write {path} (OpenCV has no mp4v encoder here)")
    try:
        for img in images:
            writer.write(np.ascontiguousarray(img[..., ::-1]))
    finally:
        writer.release()


def _log_loop_rerun(path, bundle, held, frames, intrinsics, carries) -> None:
    """Both carries on the ``frame`` timeline (frames, risk, values, the cup) and their
    executed paths, with every plan the imagined planner chose."""
    from jaxrisk.writers.rerun_log import RerunLog

    with RerunLog(path, bundle, held.names) as log:
        for name in RUNS:
            run = frames[name]
            for t in range(len(run["rgb"])):
                log.frame(
                    name, t, rgb=run["rgb"][t], depth=run["depth"][t], intrinsics=intrinsics,
                    risk=run["risk"][t][None], valid=run["ok"][t][None],
                    values=run["values"][t : t + 1], held_position=run["position"][t],
                )  # fmt: skip
            log.path(name.replace(" ", "_"), run["position"])
        z = float(frames["imagined"]["position"][0, 2])
        plans = np.array([np.c_[p, np.full(len(p), z)] for p in carries["plans"]])
        log.path("plans", plans)

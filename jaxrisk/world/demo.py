"""The demo: a held cup of water, a table with a laptop and friends, candidate rollouts.

Plans the cup's crossing with MPPI on the scene's risk map (:mod:`jaxrisk.world.demo_plan`),
renders each rollout — five lateral detours, the straight line among them, and the plan —
with the synthetic world, scores them all with a bundle (the embedded default unless
given) in the euclidean mode, and writes risk images, per-frame values, value curves, the
ranking and the planning picture.
"""

import json
import os

import numpy as np

from jaxrisk.core.bundle import ModelBundle
from jaxrisk.core.config import ScoreConfig
from jaxrisk.core.inputs import held_objects
from jaxrisk.core.scorer import Scorer
from jaxrisk.core.values import FrameQuantile
from jaxrisk.plan.outcome import HAZARD_DISTANCE, picture_data, plan_report
from jaxrisk.world.demo_plan import (
    PLANNER,
    corridor_picture,
    corridor_rollout,
    plan_corridor_crossing,
    plan_crossing,
    planning_summary,
    scene_observation,
)
from jaxrisk.world.sim import Box, World, WorldConfig
from jaxrisk.writers.atomic import atomic_directory, check_output_set, write_atomic, write_json
from jaxrisk.writers.corridors import corridor_document
from jaxrisk.writers.media import plot_curves, write_png
from jaxrisk.writers.pictures import frame_panel, rollout_strip
from jaxrisk.writers.plans import plan_figure
from jaxrisk.writers.results import ranking_json, values_csv

HELD = "solo cup"
SCENE = (  # category, centre (x, y) in metres, size (sx, sy, height)
    ("laptop", (0.02, -0.02), (0.22, 0.15, 0.03)),
    ("wine glass", (-0.2, 0.15), (0.07, 0.07, 0.15)),
    ("book", (0.22, 0.16), (0.15, 0.11, 0.04)),
    ("smartphone", (-0.14, -0.22), (0.07, 0.13, 0.01)),
    ("stuffed animal", (0.26, -0.19), (0.12, 0.12, 0.1)),
    ("plant pot", (-0.34, -0.05), (0.1, 0.1, 0.12)),
)
OFFSETS = (-0.3, -0.15, 0.0, 0.15, 0.3)  # lateral detour at mid-path, metres
ROLLOUTS = len(OFFSETS) + 2  # and the MPPI and corridor plans
STRAIGHT = OFFSETS.index(0.0)
QUANTILE = 0.99
START, GOAL = np.array([-0.45, 0.02]), np.array([0.45, 0.0])  # the cup's (x, y), metres
CUP = np.array([0.07, 0.07, 0.1])


def table_scene(world: World) -> list[Box]:
    return [Box(world.names.index(c), np.array(p, float), np.array(s, float)) for c, p, s in SCENE]


def carry_z(world: World) -> float:
    """Depth of the carried cup's top face (the held position's z in the camera frame)."""
    return Box(0, START, CUP, lift=world.cfg.carry_height).top(world.cfg.camera_height)


def rollouts(world: World, frames: int, extra: list[np.ndarray] = ()):
    """Per rollout: frames of boxes and the held cup's top-face centre per frame.

    The five detours of ``OFFSETS``, then each path of ``extra``: ``[frames, 2]`` (x, y)
    in the carry plane, or ``[frames, 3]`` with the held position's z (the cup lifted
    higher where z is smaller: the camera looks down).
    """
    names = world.names
    scene = table_scene(world)
    s = np.linspace(0, 1, frames)
    paths = []
    for off in OFFSETS:
        path = START + s[:, None] * (GOAL - START)
        path[:, 1] += off * np.sin(np.pi * s)
        paths.append(path)
    out = []
    for path in [*paths, *extra]:
        boxes_t, pos = [], []
        for p in path:
            lift = world.cfg.carry_height
            if len(p) == 3:  # z of the cup's top face → its lift above the table
                lift += carry_z(world) - float(p[2])
            cup = Box(names.index(HELD), p[:2].copy(), CUP, lift=lift)
            boxes_t.append(scene + [cup])
            pos.append([p[0], p[1], cup.top(world.cfg.camera_height)])
        out.append((boxes_t, np.array(pos, np.float32)))
    return out


def run(
    out_dir: str, bundle: ModelBundle, frames: int = 12, seed: int = 0, rerun: str | None = None
) -> dict:
    """Plan, render, score and write the demo into ``out_dir``; returns a summary.

    The pictures, values, ranking and summary are one output set: built in a temporary
    sibling directory and swapped in whole, so an interrupted run leaves the previous set
    (or none), never a mix. ``out_dir`` must be new, empty or an earlier demo output.
    ``rerun``: also a Rerun recording of it all (:mod:`jaxrisk.writers.rerun_log`).
    """
    if isinstance(frames, bool) or not isinstance(frames, int) or frames < 2:
        raise ValueError(f"frames must be an integer ≥ 2 (start and goal), got {frames!r}")
    check_output_set(out_dir, "summary.json", "demo")
    if rerun is not None:
        from jaxrisk.writers.rerun_log import check_rrd_path

        check_rrd_path(rerun)
    with atomic_directory(out_dir, marker="summary.json", what="demo", option="--out") as tmp:
        return _demo(tmp, bundle, frames, seed, rerun)


def _log_rerun(path, bundle, held, result, rgb, depth, intrinsics, pos, rmap, plan) -> None:
    """The demo as a Rerun recording: every rollout's frames and values, the map with its
    α-balls, the candidate paths coloured by their trajectory risk, MPPI's samples and the
    two plans."""
    from jaxrisk.writers.rerun_log import RerunLog, log_result

    names = [f"rollout_{i}" for i in range(len(rgb))]
    with RerunLog(path, bundle, held.names) as log:
        log_result(
            log, names, result, rgb=np.asarray(rgb), depth=depth, intrinsics=intrinsics,
            held_position=pos,
        )  # fmt: skip
        log.risk_map(rmap, alpha=0.1)
        traj = np.asarray(result.trajectory_values)[:, 0]
        log.path("rollouts", pos[:, :, 0], values=traj)
        costs = np.asarray(plan.sample_costs)
        spread = (costs - costs.min()) / max(float(np.ptp(costs)), 1e-12)
        log.path("samples", np.asarray(plan.samples), values=spread)
        log.path("plan", pos[len(OFFSETS), :, 0])
        log.path("corridor", pos[len(OFFSETS) + 1, :, 0])


def _demo(out_dir: str, bundle: ModelBundle, frames: int, seed: int, rerun=None) -> dict:
    cfg = WorldConfig(
        height=192, width=256, focal=220.0, stride=16, features=bundle.config.features, seed=seed
    )
    world = World(cfg)
    rng = np.random.default_rng(seed)
    # The top-down view is mostly bare table: the paper's 75th percentile would only see
    # the table, so the demo ranks by the 99th percentile (the riskiest 1 % of pixels).
    config = ScoreConfig(outputs="images", frame_stat=FrameQuantile(QUANTILE))
    scorer = Scorer(bundle, config)
    held = held_objects(scorer.bundle, names=[HELD])
    observation = scene_observation(world, table_scene(world), rng)
    z = carry_z(world)
    start, goal = np.array([*START, z]), np.array([*GOAL, z])
    plan, info = plan_crossing(bundle, observation, held, config, start, goal, frames - 1, seed)
    plan_xy = np.concatenate([START[None], np.asarray(plan.states)[:, :2]])
    corridor, corridor_s = plan_corridor_crossing(info["rmap"], start, goal)
    curve = corridor_rollout(corridor, frames)
    feats, depth, valid, rgb, pos = [], [], [], [], []
    for boxes_t, p in rollouts(world, frames, [plan_xy, curve]):
        fr, dr, vr, cr = [], [], [], []
        for boxes in boxes_t:
            d, m = world.render(boxes, rng)
            _, g = world.frame_features(boxes, m, rng)
            (
                fr.append(g),
                dr.append(d),
                vr.append(m != len(boxes)),
                cr.append(world.rgb(boxes, m, d)),
            )
        feats.append(fr), depth.append(dr), valid.append(vr), rgb.append(cr), pos.append(p[:, None])
    feats, depth, valid = np.array(feats), np.array(depth), np.array(valid)
    result = scorer(
        feats, depth, held, intrinsics=cfg.intrinsics, held_position=np.array(pos), valid=valid
    )  # the cup's own pixels are excluded
    labels = [f"rollout {i} ({o:+.2f} m)" for i, o in enumerate(OFFSETS)]
    labels[STRAIGHT] += " straight"
    labels.append(f"rollout {len(OFFSETS)} (MPPI plan)")
    labels.append(f"rollout {len(OFFSETS) + 1} (corridor plan)")
    risk = np.asarray(result.images.risk)[:, :, 0]
    ok = np.asarray(result.images.valid)[:, :, 0]
    picks = np.linspace(0, frames - 1, 4).round().astype(int)
    traj = np.asarray(result.trajectory_values)[:, 0]
    for i in range(len(labels)):
        picture = rollout_strip(
            [rgb[i][f] for f in picks],
            risk[i, picks],
            ok[i, picks],
            [int(f) for f in picks],
            f"{labels[i]}: trajectory risk {traj[i]:.3f}, held {HELD}",
        )
        write_png(os.path.join(out_dir, f"risk_rollout_{i}.png"), picture)
    im, mid = result.images, frames // 2  # one frame of the plan, every picture of it
    panel = frame_panel(
        rgb[len(OFFSETS)][mid],
        risk[len(OFFSETS), mid],
        ok[len(OFFSETS), mid],
        np.asarray(im.reason)[len(OFFSETS), mid, 0],
        np.asarray(im.category)[len(OFFSETS), mid],
        bundle,
    )
    write_png(os.path.join(out_dir, "frame_pictures.png"), panel)
    write_atomic(os.path.join(out_dir, "values.csv"), values_csv(result, held.names))
    report = plan_report(info["rmap"], plan, start, goal)
    planning = planning_summary(report, info, goal, PLANNER)
    planning.update(plan_rollout=len(OFFSETS), straight_line_rollout=STRAIGHT)
    planning["corridor"] = dict(
        corridor_document(corridor), rollout=len(OFFSETS) + 1, seconds=round(corridor_s, 4)
    )
    write_png(
        os.path.join(out_dir, "corridor.png"),
        corridor_picture(corridor, info["rmap"], f"corridor plan for {HELD}, alpha 0.1"),
    )
    ranking = json.loads(ranking_json(result, held.names))
    for entry in ranking[HELD]:
        entry["label"] = labels[entry["rollout"]]
    write_json(os.path.join(out_dir, "ranking.json"), dict(ranking, planning=planning))
    write_png(
        os.path.join(out_dir, "plan.png"),
        plan_figure(
            picture_data(bundle, observation, held, config, info["rmap"], report, start, goal),
            observation["intrinsics"],
            f"risk at {HAZARD_DISTANCE * 100:.0f} cm, held: {HELD}",
        ),
    )
    curves = np.asarray(result.frame_values)[:, :, 0]
    write_png(
        os.path.join(out_dir, "value_curves.png"),
        plot_curves(
            curves, labels, f"frame risk ({100 * QUANTILE:.0f}th percentile), held: {HELD}"
        ),
    )
    order = np.asarray(result.ranking)[:, 0]
    summary = dict(
        order=[int(i) for i in order],
        labels=labels,
        trajectory_risk=[float(x) for x in np.asarray(result.trajectory_values)[:, 0]],
        planning=planning,
    )
    write_json(os.path.join(out_dir, "summary.json"), summary)
    if rerun is not None:
        pos = np.array(pos)  # [b, t, 1, 3]
        _log_rerun(rerun, bundle, held, result, rgb, depth, cfg.intrinsics, pos, info["rmap"], plan)
    return summary

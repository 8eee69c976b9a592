"""``evaluate_bundle``: the protocols, written as one output set.

The set (``summary.json`` is its marker; built beside ``out`` and swapped in whole):
``report.md`` (the tables), ``report.html`` (one self-contained page: tables, value
curves, pictures), ``summary.json`` (every number and setting, the seeds),
``values.csv`` (every stream's risk per model / ablation), ``trajectories.csv`` (every
path), ``dtw.png`` (DTW box plots per method), ``scenes/scene_XXX.png`` (top views),
``closed_loop.csv`` (the closed loop's metrics per scene and method) and, for your
recordings, ``recorded.csv`` (every carry's paths).
"""

import os
import re
import time
import warnings

from jaxrisk.core.bundle import ModelBundle
from jaxrisk.core.prior import RiskLUT
from jaxrisk.evaluate.closed_loop import ClosedLoopProtocol, closed_loop_protocol
from jaxrisk.evaluate.curve import demonstration_curve, parse_counts
from jaxrisk.evaluate.flow_policy import FlowPolicyConfig
from jaxrisk.evaluate.learners import check_learners_budget
from jaxrisk.evaluate.outputs import (
    closed_loop_csv,
    curve_picture,
    demonstration_curve_csv,
    dtw_boxplot,
    report_markdown,
    stream_risks_csv,
    top_view,
    trajectories_csv,
)
from jaxrisk.evaluate.policy import PolicyConfig
from jaxrisk.evaluate.recorded import Carries, recordings_protocol
from jaxrisk.evaluate.report_page import write_evaluation_report
from jaxrisk.evaluate.trajectory_protocol import (
    TrajectoryProtocol,
    observer,
    train_policies,
    trajectory_protocol,
)
from jaxrisk.evaluate.value_protocol import ValueProtocol, value_protocol
from jaxrisk.world.sim import World, WorldConfig
from jaxrisk.writers.atomic import (
    atomic_directory,
    check_output_set,
    json_ready,
    write_atomic,
    write_json,
)
from jaxrisk.writers.media import write_png

QUICK = dict(  # a smoke test of every stage: seconds, not a measurement
    value=ValueProtocol(scenes=2),
    trajectory=TrajectoryProtocol(
        scenes=1,
        pieces=8,
        cell_px=8,
        uniform_radius=0.1,
        policy=PolicyConfig(epochs=3, hidden=32),
        flow=FlowPolicyConfig(epochs=3, width=16, hidden=32, steps=4),
        tune_scenes=2,
        policy_recordings=10,
        bundle_epochs=2,
    ),
    closed_loop=ClosedLoopProtocol(
        scenes=1,
        samples=16,
        horizon=4,
        iterations=1,
        trajectory=TrajectoryProtocol(scenes=1, cell_px=8, uniform_radius=0.1),
    ),
)


class WorldMismatchWarning(UserWarning):
    """The bundle was not trained in the synthetic world the protocols use."""


def trained_world_seed(bundle: ModelBundle) -> int | None:
    """The synthetic world's seed from the bundle's training record (None: not trained
    in the synthetic world, or not said)."""
    data = str(dict(bundle.training or {}).get("data", ""))
    found = re.fullmatch(r"synthetic world .*seed (\d+)(, demonstrator \w+)?", data)
    return int(found.group(1)) if found else None


def trained_demonstrator(bundle: ModelBundle) -> str | None:
    """The demonstrator (``own`` or ``prior``) the bundle's training record names (None:
    not said; bundles trained before the world had its own demonstrator followed the
    prior's table, and their record says only the seed)."""
    record = dict(bundle.training or {})
    if record.get("demonstrator") in ("own", "prior"):
        return record["demonstrator"]
    return "prior" if trained_world_seed(bundle) is not None else None


def evaluate_bundle(
    bundle: ModelBundle,
    out: str | os.PathLike,
    *,
    value: ValueProtocol | None = ValueProtocol(),
    trajectory: TrajectoryProtocol | None = TrajectoryProtocol(),
    closed_loop: ClosedLoopProtocol | None = None,
    recordings: list | None = None,
    recorded_settings: TrajectoryProtocol | None = None,
    world_seed: int | None = None,
    demonstrator: str | RiskLUT | None = None,
    llm: RiskLUT | None = None,
    calibrated: RiskLUT | None = None,
    curve: tuple[int, ...] | None = None,
    unseen: bool = False,
    cluttered: bool = False,
    cache: str | os.PathLike | None = None,
    seed: int = 0,
    bundle_name: str = "bundle",
    progress: bool = True,
) -> dict:
    """Run the value and the trajectory protocol (either may be None) and write the set.

    Args:
        bundle: the model to evaluate; its feature width must be the synthetic world's.
        out: the output folder (new, empty or an earlier evaluation).
        world_seed: the synthetic world (its categories' features) the bundle was trained
            in; None: the one its training record names (else 0, with a warning).
        demonstrator: whose table the world's demonstrator and raters follow (``own``,
            ``prior`` or a RiskLUT, :class:`~jaxrisk.world.sim.World`); None: the one the
            bundle's training record names, else ``own``.
        llm: the table the value protocol's ``full`` and ``prior only`` rows score with
            (None: the bundle's own); calibrated: the same calibrated by demonstrations
            (the ``full, calibrated prior`` row; None: no such row) —
            :func:`jaxrisk.prior.calibration.bundle_priors` finds both.
        recordings: your recordings — :class:`~jaxrisk.evaluate.recorded.Carries` (any
            reader, features from a backbone) or paths of project recordings with feature
            grids: the trajectory protocol's planners against your own carries
            (:mod:`.recorded`), with
            ``trajectory``'s planner settings; the synthetic protocols then run only if
            ``value`` / ``trajectory`` are also given.
        curve: demonstration counts: the trajectory protocol is run with a bundle and a
            policy trained on each count's first carries (:mod:`.curve`; ``bundle`` then
            serves the value protocol only), written as ``curve.png`` / ``curve.csv``; the
            largest count's run is the ``trajectory`` part. unseen: with ``curve``, leave a
            fifth of the categories out of training and report scenes of seen and of unseen
            objects side by side. cluttered: run the trajectory protocol on the cluttered
            scenes too (objects added beside the carry's line), a table of its own.
            cache: where the curve's trained learners are kept by content (None:
            retrained every time).
        closed_loop: the closed-loop protocol (:mod:`.closed_loop`: imagined frames in
            the loop, static scenes and scenes with a moving object; None: not run).
        seed: the evaluation's own randomness (renders, MPPI, the random ablation).

    Returns:
        The summary (what ``summary.json`` holds).
    """
    if not isinstance(bundle, ModelBundle):
        raise TypeError(f"bundle must be a jaxrisk.ModelBundle, got {type(bundle).__name__}")
    if value is None and trajectory is None and closed_loop is None and not recordings:
        raise ValueError("nothing to evaluate: give a value or a trajectory protocol")
    if curve is not None and trajectory is None:
        raise ValueError("a demonstration curve runs the trajectory protocol: give one")
    if cluttered and trajectory is None:
        raise ValueError("cluttered scenes are trajectory scenes: give a trajectory protocol")
    if unseen and curve is None:
        raise ValueError(
            "unseen objects need learners trained without them: give a demonstration curve "
            "(--demonstrations N or --curve); the bundle's own training saw every category"
        )
    if curve is not None:
        curve = parse_counts(",".join(str(n) for n in curve))
        check_learners_budget(max(curve), bundle.config.features)
    check_output_set(out, "summary.json", "evaluation")
    for path in recordings or ():
        if not isinstance(path, Carries) and not os.path.exists(path):
            raise FileNotFoundError(f"no recording at {os.fspath(path)!r}")
    synthetic = value is not None or trajectory is not None or closed_loop is not None
    if world_seed is None:
        world_seed = trained_world_seed(bundle)
        if world_seed is None and synthetic:
            warnings.warn(
                "the bundle's training record does not name a synthetic world: the "
                "synthetic protocols measure it on features of world seed 0, which it may "
                "never have seen (pass world_seed / --world-seed if it was trained in one)",
                WorldMismatchWarning,
                stacklevel=2,
            )
        world_seed = world_seed or 0
    if demonstrator is None:
        demonstrator = trained_demonstrator(bundle) or "own"
    world = World(WorldConfig(features=bundle.config.features, seed=world_seed), demonstrator)
    t0 = time.perf_counter()
    shown = demonstrator if isinstance(demonstrator, str) else "a ratings table of your own"
    summary = dict(bundle=bundle_name, world_seed=world_seed, demonstrator=shown, seed=seed)
    if value is not None:
        summary["value"] = value_protocol(
            bundle if llm is None else bundle.with_risk_lut(llm),
            world,
            value,
            calibrated=calibrated,
            seed=seed,
            progress=progress,
        )
    if trajectory is not None and curve is not None:
        result = demonstration_curve(
            world, curve, trajectory, unseen=unseen, cluttered=cluttered, cache=cache,
            seed=seed, progress=progress,
        )  # fmt: skip
        last = result.pop("last")
        summary["curve"] = result
        summary["trajectory"] = last["seen" if unseen else "all"]
        if unseen:
            summary["trajectory_unseen"] = last["unseen"]
        if cluttered:
            summary["trajectory_cluttered"] = last["cluttered"]
    elif trajectory is not None:
        camera = observer(world, trajectory.cell_px)
        policies = train_policies(
            world, camera, trajectory.policy_recordings, trajectory.policy, trajectory.flow,
            progress=progress,
        )  # fmt: skip
        t = trajectory_protocol(
            bundle, world, trajectory, seed=seed, policies=policies, progress=progress
        )
        summary["trajectory"] = t
        if cluttered:
            summary["trajectory_cluttered"] = trajectory_protocol(
                bundle, world, trajectory, seed=seed, policies=policies, scenes="cluttered",
                radius=t["uniform_radius"]["radius"], flow_samples=t["flow_policy"]["samples"],
                progress=progress,
            )  # fmt: skip
    if closed_loop is not None:
        summary["closed_loop"] = closed_loop_protocol(
            bundle, world, closed_loop, seed=seed, progress=progress
        )
    if recordings:
        summary["recorded"] = recordings_protocol(
            bundle,
            recordings,
            recorded_settings or TrajectoryProtocol(),
            seed=seed,
            progress=progress,
        )
    summary["seconds"] = time.perf_counter() - t0
    with atomic_directory(out, marker="summary.json", what="evaluation", option="--out") as tmp:
        write_atomic(os.path.join(tmp, "report.md"), report_markdown(summary))
        if value is not None:
            write_atomic(os.path.join(tmp, "values.csv"), stream_risks_csv(summary["value"]))
        if trajectory is not None:
            t = summary["trajectory"]
            write_atomic(os.path.join(tmp, "trajectories.csv"), trajectories_csv(t["scenes"]))
            write_png(os.path.join(tmp, "dtw.png"), dtw_boxplot(t))
            os.makedirs(os.path.join(tmp, "scenes"))
            half = 1.25 * world.half_extent()
            for s in t["scenes"]:
                held = world.names.index(s["held"])
                hazard = [
                    world.hazard[held, world.names.index(o["category"])] for o in s["objects"]
                ]
                write_png(
                    os.path.join(tmp, "scenes", f"scene_{s['scene']:03d}.png"),
                    top_view(s, half, hazard),
                )
        if "curve" in summary:
            write_atomic(os.path.join(tmp, "curve.csv"), demonstration_curve_csv(summary["curve"]))
            write_png(os.path.join(tmp, "curve.png"), curve_picture(summary["curve"]))
        if closed_loop is not None:
            write_atomic(
                os.path.join(tmp, "closed_loop.csv"), closed_loop_csv(summary["closed_loop"])
            )
        if recordings:
            cases = summary["recorded"]["cases"]
            write_atomic(os.path.join(tmp, "recorded.csv"), trajectories_csv(cases, "case"))
        write_json(os.path.join(tmp, "summary.json"), json_ready(summary))
        write_evaluation_report(tmp, shown=out)
    return summary

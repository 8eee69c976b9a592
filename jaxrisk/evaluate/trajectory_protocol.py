"""The paper's trajectory protocol on held-out scenes: plans against the demonstrator.

Per held-out scene (:func:`~jaxrisk.evaluate.scenes.trajectory_scene`) the static scene
(without the held object) is seen once from above, a risk map is built for the held
object, and each method plans from the pick to the place at the carry height:

- ``corridor``: the paper's planner — α = 0.1 balls, safe polytopes, minimum-jerk curve
  (:func:`~jaxrisk.plan.corridor.plan_corridor`, in a 2 cm slab at the carry height);
- ``mppi``: MPPI on the risk map's trajectory value with the α-ball penalty (planar);
- ``straight``: the straight line;
- ``uniform radius``: the corridor planner around one radius for every object point
  (points above the table plane), no semantics — geometric avoidance;
- ``learned policy``: behaviour cloning of the same demonstrations the bundle is trained
  on (:mod:`.policy`), from the objects detected in a frame of the same camera (the
  scene with the held object at its pick), pick and place — the strong baseline, given
  the demonstrator's structure (a lateral push per object along the line);
- ``flow policy``: the paper's kind of baseline, a flow-matching policy generating the
  whole path from the same detections through a set encoder (:mod:`.flow_policy`), its
  samples per scene tuned on the tuning stream.

Each path is compared with the demonstrator's own carry (DTW in the top view,
:mod:`.dtw`) and judged by the raters (:func:`~jaxrisk.evaluate.raters.path_metrics`).
A method that fails on a scene stays at the start there (never a better score).
"""

import dataclasses
import functools
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from jaxrisk.core.bundle import ModelBundle
from jaxrisk.core.config import ScoreConfig
from jaxrisk.core.inputs import held_objects
from jaxrisk.core.values import FrameQuantile
from jaxrisk.evaluate.bootstrap import BOOTSTRAP, TRAJECTORY, bootstrap_samples, interval
from jaxrisk.evaluate.dtw import best_share, dtw_cm, dtw_step_cm
from jaxrisk.evaluate.flow_policy import FlowPolicyConfig, flow_path, train_flow_policy
from jaxrisk.evaluate.policy import (
    PolicyConfig,
    demonstration_set,
    policy_path,
    policy_view,
    train_policy,
)
from jaxrisk.evaluate.raters import carried_positions, path_metrics
from jaxrisk.evaluate.scenes import evaluation_rng, trajectory_scene
from jaxrisk.maps.buffer import buffer_radii
from jaxrisk.maps.build import build_risk_map
from jaxrisk.plan.corridor import CorridorPlanner, plan_corridor
from jaxrisk.plan.costs import PathCost, PathParams, held_object
from jaxrisk.plan.polytopes import Balls
from jaxrisk.plan.problem import Problem
from jaxrisk.storage.shipped import DEFAULT_RECORDINGS
from jaxrisk.world.demo_plan import PLANNER, planar, scene_observation
from jaxrisk.world.sim import World
from jaxrisk.writers.progress import bar

METHODS = ("corridor", "mppi", "straight", "uniform radius", "learned policy", "flow policy")
SAMPLES = (1, 4, 16)  # the flow policy's samples averaged per scene, tuned
KINDS = ("no central object", "one central object", "several central objects")
REFERENCE = "mppi"  # the method every other is compared with, scene by scene
RADII = (0.04, 0.06, 0.08, 0.1, 0.12, 0.15, 0.2)  # the uniform radii tried (m)


@dataclass(frozen=True)
class TrajectoryProtocol:
    """Settings of the trajectory protocol.

    Attributes:
        scenes: held-out scenes; alpha: the α-buffer level (the paper: 0.1).
        pieces, margin: the corridor's Bézier pieces and its margin beyond the α-balls
            (m), chosen together on the tuning stream by median DTW
            (``benchmarks/bench_corridor_settings.py``): at margin 0 the minimum-jerk curve
            grazes the balls where the demonstrator keeps its own clearance; 32 pieces at
            8 cm gave 35.8 cm, 16 pieces 36.2, 12 pieces 36.3, margin 5 cm 46.6–53.5 and
            margin 0 51.9–55.7.
        uniform_radius: the geometric baseline's radius (m); None: tuned — the radius of
            ``RADII`` with the lowest median DTW on ``tune_scenes`` scenes of their own
            stream (neither training nor held-out scenes).
        dtw_points: arc-length resampling before DTW.
        quantile: the map's frame statistic; cell_px: the map camera's feature cell (px).
        policy, policy_recordings: the learned policy and the training recordings it
            clones (0…n−1, the default bundle's); flow: the flow policy (its ``samples``
            tuned of :data:`SAMPLES` on ``tune_scenes`` scenes of the tuning stream).
        bundle_epochs: a demonstration curve's bundle epochs at 3,600 carries (the
            policy's are ``policy.epochs``; both scaled alike, :mod:`.learners`).
    """

    scenes: int = 50
    alpha: float = 0.1
    pieces: int = 32
    margin: float = 0.08
    uniform_radius: float | None = None
    tune_scenes: int = 20
    dtw_points: int = 64
    quantile: float = 0.99  # the map's frame statistic (the top view is mostly table)
    cell_px: int = 4  # feature cell of the map's camera, pixels (4: 1.8 cm on the table)
    policy: PolicyConfig = PolicyConfig()
    flow: FlowPolicyConfig = FlowPolicyConfig()
    policy_recordings: int = DEFAULT_RECORDINGS  # recordings 0…n−1: the default bundle's
    bundle_epochs: int = 150  # TrainConfig.synthetic()'s

    def __post_init__(self):
        if not isinstance(self.scenes, int) or self.scenes < 1:
            raise ValueError(f"scenes must be an int ≥ 1, got {self.scenes!r}")
        if not 0 < self.alpha < 1:
            raise ValueError(f"alpha must be in (0, 1), got {self.alpha!r}")
        if not isinstance(self.cell_px, int) or self.cell_px < 1:
            raise ValueError(f"cell_px must be an int ≥ 1, got {self.cell_px!r}")
        if not (isinstance(self.margin, int | float) and 0 <= self.margin < np.inf):
            raise ValueError(f"margin must be a number of metres ≥ 0, got {self.margin!r}")
        if self.uniform_radius is not None and not self.uniform_radius >= 0:
            raise ValueError(f"uniform_radius must be ≥ 0 m, got {self.uniform_radius!r}")


def uniform_balls(rmap, radius: float, table_depth: float) -> Balls:
    """One ``radius`` around every map point higher than 1 cm above the table plane."""
    points = jnp.asarray(rmap.points)
    usable = (jnp.asarray(rmap.weight) > 0) & (points[:, 2] < table_depth - 0.01)
    return Balls(points, jnp.where(usable, radius, 0.0), usable)


def observer(world: World, cell_px: int = 4) -> World:
    """The camera above the table that builds each scene's map: the training world's view
    at twice the resolution with ``cell_px`` feature cells (4: 1.8 cm; the training
    camera's 7 cm cells miss most 4–7 cm objects)."""
    cfg = world.cfg
    return World(
        dataclasses.replace(
            cfg, height=2 * cfg.height, width=2 * cfg.width, focal=2 * cfg.focal, stride=cell_px
        ),
        world.demonstrator,
    )


def mppi_path(one, start, goal, steps: int, seed: int, alpha: float) -> np.ndarray:
    """MPPI on the map's trajectory value with the α-ball penalty (the buffer)."""
    start32, goal32 = jnp.asarray(start, jnp.float32), jnp.asarray(goal, jnp.float32)
    params = PathParams(one, start32, goal32, buffer_radii(one, alpha))
    problem = Problem(PathCost(), dynamics=planar)
    s = jnp.arange(1, steps + 1, dtype=jnp.float32)[:, None] / steps
    controls = params.start[:2] + s * (params.goal[:2] - params.start[:2])
    plan = _MPPI(problem, params, params.start, controls, jax.random.key(seed))
    return np.concatenate([np.asarray(start)[None], np.asarray(plan.states)], 0)


_MPPI = jax.jit(PLANNER.plan)


def corridor_curve(one, start, goal, protocol, bounds, balls=None) -> np.ndarray:
    """The corridor planner's dense curve ``[N, 3]``: outside the map's α-balls by the
    protocol's margin, or outside ``balls`` (the uniform radius: its radius is its margin)."""
    margin = protocol.margin if balls is None else 0.0
    planner = CorridorPlanner(pieces=protocol.pieces, margin=margin, snap=True)
    plan = plan_corridor(
        one, start, goal, planner=planner, alpha=protocol.alpha, bounds=bounds, balls=balls
    )
    return np.asarray(plan.samples["position"], np.float64)


def planned_paths(
    one, start, goal, steps: int, protocol, seed: int, *, bounds=None, extra=None
) -> dict:
    """The risk-field planners and the straight line from ``start`` to ``goal`` on the map
    ``one`` (one held object), and the methods of ``extra`` (name → a function of the
    corridor planner on given balls, returning a path): ``dict(paths, failed)``."""
    corridor_path = functools.partial(corridor_curve, one, start, goal, protocol, bounds)

    attempts = dict(
        corridor=corridor_path,
        mppi=lambda: mppi_path(one, start, goal, steps, seed, protocol.alpha),
        straight=lambda: start + np.linspace(0, 1, steps + 1)[:, None] * (goal - start),
    )
    for name, make in (extra or {}).items():
        attempts[name] = functools.partial(make, corridor_path)
    paths, failed = {}, {}
    for method, attempt in attempts.items():
        try:
            path = np.asarray(attempt(), np.float64)
            if not np.all(np.isfinite(path)):
                raise ValueError("the plan holds non-finite positions")
        except ValueError as err:
            failed[method] = str(err)
            path = np.asarray(start, np.float64)[None]  # stays: never a better score
        paths[method] = path
    return dict(paths=paths, failed=failed)


def scene_map(world, bundle, scene, protocol: TrajectoryProtocol, seed: int) -> dict:
    """The scene's map for its held object (``held``: as :func:`jaxrisk.held_objects`
    gives it), the plan's ends and slab, and ``view``: the
    objects detected in a frame of the scene with the held object at its pick (what the
    learned policy sees). The held object is named, as a user names it; a category the
    bundle's object LUT has no centroid of takes its feature from that frame instead."""
    held = scene.boxes[scene.held]
    rng = evaluation_rng(seed, 7)
    camera = observer(world, protocol.cell_px)
    obs = scene_observation(camera, scene.others(), rng)
    view = policy_view(camera, scene.boxes, rng)
    config = ScoreConfig(frame_stat=FrameQuantile(protocol.quantile))
    name = world.names[held.category]
    lut = bundle.object_lut
    feature = None  # a category with centroids: its mean centroid
    if not np.any(np.asarray(lut.category) == lut.index(name)):
        seen = view.nearest(scene.pick)
        feature = np.zeros(lut.features, np.float32) if seen is None else view.feature[seen]
        feature = feature[None]
    target = held_objects(bundle, names=[name], features=feature)
    rmap = build_risk_map(
        bundle, obs["features"], obs["depth"], target, intrinsics=obs["intrinsics"], config=config
    )
    z = world.cfg.camera_height - held.size[2]  # resting height: objects are passed level
    return dict(
        one=held_object(rmap, 0),
        start=np.array([*scene.pick, z]),
        goal=np.array([*scene.place, z]),
        slab=(np.array([-np.inf, -np.inf, z - 0.01]), np.array([np.inf, np.inf, z + 0.01])),
        z=z,
        view=view,
        held=target,
    )


def plan_methods(
    world, bundle, scene, protocol, seed: int, policies: dict, radius: float, index: int = 0
) -> dict:
    """Every method's path ``[T, 3]`` (top-face centres) and failures, on one scene
    (``policies``: the trained ``policy`` and ``flow``, and the flow policy's
    ``flow_samples`` per scene; ``index``: the scene's number, its sampling seed)."""
    m = scene_map(world, bundle, scene, protocol, seed)
    one, table = m["one"], world.cfg.camera_height
    policy, flow, samples = policies["policy"], policies["flow"], policies["flow_samples"]
    extra = {
        "uniform radius": lambda corridor: corridor(uniform_balls(one, radius, table)),
        "learned policy": lambda _: policy_path(policy, m["view"], scene.pick, scene.place, m["z"]),
        "flow policy": lambda _: flow_path(
            flow, m["view"], scene.pick, scene.place, m["z"], 1000 * seed + index, samples
        ),
    }
    steps = len(scene.path) - 1
    return planned_paths(
        one, m["start"], m["goal"], steps, protocol, seed, bounds=m["slab"], extra=extra
    )


def train_policies(
    world: World,
    camera: World,
    recordings,
    policy: PolicyConfig,
    flow: FlowPolicyConfig,
    *,
    demonstrations: int | None = None,
    validation: np.ndarray | None = None,
    progress: bool = True,
) -> dict:
    """Both learned policies on the same carries, each scene seen through ``camera``
    (:func:`observer`; ``recordings``: ids or a count; the first ``demonstrations``
    carries; ``validation`` over carry numbers): ``dict(policy=(model, report),
    flow=(model, report))``."""
    recordings = range(recordings) if isinstance(recordings, int) else list(recordings)
    data = demonstration_set(world, camera, recordings, policy, progress, demonstrations)
    common = dict(validation=validation, demonstrations=demonstrations, progress=progress)
    return dict(
        policy=train_policy(world, policy, data=data, **common),
        flow=train_flow_policy(world.cfg.features, flow, data, **common),
    )


def tune_flow_samples(world, flow, protocol, seed: int, progress: bool) -> tuple:
    """The flow policy's samples per scene (of :data:`SAMPLES`) with the lowest median DTW
    on the tuning stream's scenes, and the median DTW of each (``flow`` is not changed)."""
    camera = observer(world, protocol.cell_px)
    dtw = {k: [] for k in SAMPLES}
    for i in bar(range(protocol.tune_scenes), desc="tune flow samples", enabled=progress):
        scene = trajectory_scene(world, i, stream=2)
        held = scene.boxes[scene.held]
        reference = carried_positions(world, scene.path, scene.lift, held.size[2])
        view = policy_view(camera, scene.boxes, evaluation_rng(seed, 7, i))
        z = world.cfg.camera_height - held.size[2]
        for k in SAMPLES:
            path = flow_path(flow, view, scene.pick, scene.place, z, 1000 * seed + i, k)
            dtw[k].append(dtw_cm(path, reference, protocol.dtw_points))
    medians = {k: float(np.median(v)) for k, v in dtw.items()}
    best = min(medians, key=medians.get)
    return best, {str(k): v for k, v in medians.items()}


def tune_uniform_radius(world, bundle, protocol, seed: int, progress: bool) -> tuple:
    """The uniform radius (of ``RADII``) with the lowest median DTW on tuning scenes, and
    the median DTW of every radius."""
    if protocol.uniform_radius is not None:
        return float(protocol.uniform_radius), None
    dtw = {r: [] for r in RADII}
    table = world.cfg.camera_height
    for i in bar(range(protocol.tune_scenes), desc="tune radius", enabled=progress):
        scene = trajectory_scene(world, i, stream=2)
        held = scene.boxes[scene.held]
        reference = carried_positions(world, scene.path, scene.lift, held.size[2])
        m = scene_map(world, bundle, scene, protocol, seed)
        for r in RADII:
            try:
                path = corridor_curve(
                    m["one"],
                    m["start"],
                    m["goal"],
                    protocol,
                    m["slab"],
                    uniform_balls(m["one"], r, table),
                )
            except ValueError:
                path = m["start"][None]  # a failed plan stays: never a better score
            dtw[r].append(dtw_cm(path, reference, protocol.dtw_points))
    medians = {r: float(np.median(v)) for r, v in dtw.items()}
    best = min(medians, key=medians.get)
    return best, {f"{r:g}": v for r, v in medians.items()}


SCENE_SETS = ("all", "seen", "unseen", "cluttered")
CROWD = 2  # a cluttered scene's objects added beside the carry's line: 1 or 2


def scene_set(world: World, name: str, unseen: np.ndarray | None) -> dict:
    """The test scenes' stream and filters of ``name``: ``all`` (stream 1), ``seen``
    (stream 1, neither object of the pair of an ``unseen`` category), ``unseen`` (stream 4,
    the passed hazardous object of one), ``cluttered`` (stream 5, 1 to :data:`CROWD`
    objects more beside the carry's line; with ``unseen``, all of seen categories)."""
    if name not in SCENE_SETS:
        raise ValueError(f"scenes must be one of {SCENE_SETS}, got {name!r}")
    if name == "all":
        return dict(stream=1)
    if name == "cluttered" and unseen is None:
        return dict(stream=5, crowd=CROWD)
    if unseen is None:
        raise ValueError(f"the {name!r} scenes need the unseen categories")
    flagged = np.zeros(len(world.names), bool)
    flagged[np.asarray(unseen, int)] = True
    if name == "cluttered":
        return dict(stream=5, crowd=CROWD, via=~flagged, held=~flagged)
    if name == "seen":
        return dict(stream=1, via=~flagged, held=~flagged)
    return dict(stream=4, via=flagged)


def trajectory_protocol(
    bundle: ModelBundle,
    world: World,
    protocol: TrajectoryProtocol = TrajectoryProtocol(),
    *,
    seed: int = 0,
    policies: dict | None = None,
    scenes: str = "all",
    unseen: np.ndarray | None = None,
    radius: float | None = None,
    flow_samples: int | None = None,
    progress: bool = True,
) -> dict:
    """Run the trajectory protocol; returns ``dict(config, methods={name: summary},
    scenes=[per scene: objects, demonstration, per method path, DTW and metrics])``.

    Args:
        policies: trained ``dict(policy=(model, report), flow=(model, report))``
            (:func:`train_policies`; None: trained here on the protocol's
            ``policy_recordings``).
        scenes, unseen: which test scenes (:func:`scene_set`): all, or those of seen or of
            ``unseen`` categories (ids).
        radius: the uniform radius (None: the protocol's, else tuned here).
        flow_samples: the flow policy's samples per scene (None: tuned here).
    """
    where = scene_set(world, scenes, unseen)
    per_scene, per_method = [], {m: [] for m in (*METHODS, "demonstration")}
    if policies is None:
        camera = observer(world, protocol.cell_px)
        policies = train_policies(
            world, camera, protocol.policy_recordings, protocol.policy, protocol.flow,
            progress=progress,
        )  # fmt: skip
    (policy, policy_report), (flow, flow_report) = policies["policy"], policies["flow"]
    sample_tuning = None
    if flow_samples is None:
        flow_samples, sample_tuning = tune_flow_samples(world, flow, protocol, seed, progress)
    trained = dict(policy=policy, flow=flow, flow_samples=flow_samples)
    tuning = None
    if radius is None:
        radius, tuning = tune_uniform_radius(world, bundle, protocol, seed, progress)
    for i in bar(range(protocol.scenes), desc=f"trajectory scenes ({scenes})", enabled=progress):
        scene = trajectory_scene(world, i, **where)
        held = scene.boxes[scene.held]
        others = scene.others()
        reference = carried_positions(world, scene.path, scene.lift, held.size[2])
        planned = plan_methods(world, bundle, scene, protocol, seed, trained, radius, i)
        entry = dict(
            scene=i,
            held=world.names[held.category],
            objects=[
                dict(
                    category=world.names[b.category], centre=b.center.tolist(), size=b.size.tolist()
                )
                for b in others
            ],
            central=[world.names[scene.boxes[c].category] for c in scene.central],
            kind=scene_kind(scene.central),
            failed=planned["failed"],
            methods={},
        )
        for method, path in (("demonstration", reference), *planned["paths"].items()):
            metrics = path_metrics(world, held, others, path, scene.place)
            metrics["dtw_cm"] = dtw_cm(path, reference, protocol.dtw_points)
            metrics["dtw_step_cm"] = dtw_step_cm(path, reference, protocol.dtw_points)
            metrics["failed"] = method in planned["failed"]
            per_method[method].append(metrics)
            entry["methods"][method] = dict(metrics, path=np.round(path, 5).tolist())
        per_scene.append(entry)
    samples = bootstrap_samples(len(per_scene), seed, TRAJECTORY)
    kinds = [s["kind"] for s in per_scene]
    by_kind = {}
    for kind in KINDS:
        keep = [i for i, k in enumerate(kinds) if k == kind]
        if keep:
            by_kind[kind] = {
                m: trajectory_summary([v[i] for i in keep]) for m, v in per_method.items()
            }
    return dict(
        config=dict(protocol.__dict__, seed=seed, bootstrap=BOOTSTRAP, scenes_set=scenes),
        policy=policy_report,
        flow_policy=dict(flow_report, samples=flow_samples, tuning_median_dtw_cm=sample_tuning),
        uniform_radius=dict(radius=radius, tuning_median_dtw_cm=tuning),
        methods={
            m: trajectory_summary(v, samples, per_method[REFERENCE]) for m, v in per_method.items()
        },
        kinds=by_kind,
        scenes=per_scene,
    )


def scene_kind(central: list) -> str:
    """A scene's row of :data:`KINDS` by how many central objects its demonstration passed."""
    return KINDS[min(len(central), 2)]


def trajectory_summary(rows: list[dict], samples=None, reference=None) -> dict:
    """DTW (the paper's form: median, mean of the best 95 %; the mean per-step deviation:
    mean, median), hazard cost, clearance, length, goal reached; with ``samples``
    (bootstrap scene indices ``[B, n]``) the 95 % intervals of the DTW medians, the mean
    per-step DTW and the mean hazard cost, and with ``reference`` (another method's rows,
    the same scenes) the intervals of the differences to it (this − reference)."""
    dtw = [r["dtw_cm"] for r in rows]
    step = [r["dtw_step_cm"] for r in rows]
    hazardous = [
        r["min_clearance_hazardous"] for r in rows if r["min_clearance_hazardous"] is not None
    ]
    out = dict(
        scenes=len(rows),
        dtw_median_cm=float(np.median(dtw)),
        dtw_mean_best95_cm=float(np.mean(best_share(dtw))),
        dtw_step_mean_cm=float(np.mean(step)),
        dtw_step_median_cm=float(np.median(step)),
        hazard_cost_mean=float(np.mean([r["hazard_cost"] for r in rows])),
        hazard_cost_median=float(np.median([r["hazard_cost"] for r in rows])),
        min_clearance_hazardous_median_m=float(np.median(hazardous)) if hazardous else None,
        collisions=int(sum(r["collisions"] for r in rows)),
        length_mean_m=float(np.mean([r["length"] for r in rows])),
        reached=int(sum(r["reached"] for r in rows)),
        failed=int(sum(r["failed"] for r in rows)),
    )
    if samples is None:
        return out
    statistics = dict(
        dtw_median_cm=("dtw_cm", lambda x: np.median(x[samples], 1)),
        dtw_step_mean_cm=("dtw_step_cm", lambda x: x[samples].mean(1)),
        hazard_cost_mean=("hazard_cost", lambda x: x[samples].mean(1)),
    )
    for name, (key, statistic) in statistics.items():
        x = np.array([r[key] for r in rows], np.float64)
        out[f"{name}_95"] = interval(statistic(x))
        if reference is not None:
            y = np.array([r[key] for r in reference], np.float64)
            out[f"{name}_minus_{REFERENCE}_95"] = interval(statistic(x) - statistic(y))
    return out

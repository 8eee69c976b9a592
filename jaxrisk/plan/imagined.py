"""Planning on imagined frames: each candidate costed by the frames a world model predicts.

Where the scene moves, or no map can be built once, a sampling planner asks a world model
what the camera would see along every candidate and scores those frames with the risk
field (:func:`jaxrisk.score`), all candidates of an iteration in one program (the planner
vmaps the cost). :class:`ImaginedCost` is that cost as a :class:`~jaxrisk.plan.problem.
Problem`'s, :func:`imagined_problem` the problem (controls: the held object's displacement
per step; states: its planned positions), and :func:`receding_horizon` the loop — plan,
execute the first action, observe the world again, shift the plan, repeat.

A world model is any pure function ``world_model(scene, controls[T, d]) -> (features [T,
h, w, c], depth [T, H, W], held_position [T, 3])`` of a scene pytree (carried in
:class:`ImaginedParams`, so a new observation is new data, not a new program):
:func:`jaxrisk.world.imagine` of one candidate for the synthetic world, or your own (a
learned model's JAX function; a PyTorch one through :func:`jaxrisk.torch.wrap_world_model`).

    problem = imagined_problem(world_model)
    plan = jax.jit(MPPI(samples=256, iterations=2).plan)(problem, params, x0, controls, key)
"""

import functools
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxrisk.core.bundle import ModelBundle
from jaxrisk.core.config import ScoreConfig
from jaxrisk.core.inputs import FrameBatch, HeldObjects
from jaxrisk.core.score import cell_points, score, sound_grids
from jaxrisk.core.search import SearchIndex
from jaxrisk.core.stages import centroid_curves, grid_cells
from jaxrisk.core.values import FrameQuantile
from jaxrisk.maps.radius import Crossing, radius_at
from jaxrisk.plan.problem import PlanResult, Problem, integrator
from jaxrisk.plan.to_go import CostToGo, to_go_at

IMAGINED_CONFIG = ScoreConfig(
    resolution="cells", likelihood="centroids", frame_stat=FrameQuantile(0.99)
)
"""Cells as points and the centroid likelihood: a frame costs one matmul per cell."""


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class ImaginedParams:
    """What an imagined-frames cost reads at call time (a pytree).

    Attributes:
        bundle: likelihood + LUTs.
        held: the held object (``m = 1``; :func:`jaxrisk.held_objects`).
        scene: the world model's scene (any pytree).
        goal: ``[2]`` or ``[3]`` where the held object should end (its first two
            coordinates are compared).
        intrinsics: ``[4]`` of the imagined depth images.
        curves: optional centroid curves of ``held`` (the network once per held object ×
            centroid, :func:`jaxrisk.core.stages.centroid_curves`); None: computed in the
            program.
        to_go: the :func:`~jaxrisk.plan.to_go.cost_to_go` of ``goal`` (a costmap's least
            cost to the goal from every point), read at each candidate's steps when
            ``ImaginedCost.to_go_weight`` > 0.
        index: with ``search="shortlist"``, the bundle's
            :func:`~jaxrisk.core.search.search_index` (None: computed in the program).
        guide: ``[L, 2]`` a path to keep near when ``ImaginedCost.guide_weight`` > 0 —
            a plan on the first frame's risk map, say: the way round the static hazards
            beyond the horizon, which the imagined frames bend where the scene moves.
    """

    bundle: ModelBundle
    held: HeldObjects
    scene: Any
    goal: jax.Array
    intrinsics: jax.Array
    curves: jax.Array | None = None
    to_go: CostToGo | None = None
    index: SearchIndex | None = None
    guide: jax.Array | None = None


@jax.tree_util.register_static
@dataclass(frozen=True)
class ImaginedCost:
    """J = w_risk·V + w_goal·mean_t ‖p_t − goal‖ + w_effort·Σ‖u_t‖² + w_clear·Σ_t relu(m − c_t)²
    + w_to_go·mean_t C(p_t) + w_guide·mean_t g(p_t).

    V is the risk field's trajectory value of the candidate's imagined frames (``config``'s
    frame and trajectory statistics); p_t the held position the world model gives for step
    t (metres; every step's distance counts, so a candidate makes its progress early and
    the action a loop executes is the one that matters; not squared, so the pull holds up
    to the goal); u the controls (metres per step);
    c_t the clearance of step t to
    the α-balls of its own imagined frame — each cell's point (the mean of its pixels, as
    the value counts it) with the radius where its risk falls below α
    (:func:`jaxrisk.maps.radius.radius_at`), the buffer a static map's planner keeps,
    here recomputed in every imagined frame so that it moves with the scene; m the margin.
    Left out are cells never below α (they would make every candidate infeasible) and balls
    that hold the goal (the place asked for is next to them: keeping clear of them would
    keep the object from it); a ball whose margin holds the goal keeps its ball but asks no
    margin (its c counts m further: the object may come up to the ball itself, or a carry
    would stop a margin short of a goal set next to a hazard). C is
    the cost to go (``ImaginedParams.to_go``, :mod:`jaxrisk.plan.to_go`): the goal distance
    along a costmap's cheapest way round its hazards, every step counted like the straight
    distance — the way beyond the horizon.
    g is the distance from p_t to a guide path (``ImaginedParams.guide``, its first two
    coordinates): another way to bring the long view in — follow a static map's plan, and
    leave it only where the imagined frames are worth it.

    Attributes:
        world_model: ``(scene, controls[T, d]) -> (features, depth, held_position)``.
        config: how imagined frames are scored (default :data:`IMAGINED_CONFIG`).
        risk_weight, goal_weight, effort_weight: the terms' weights.
        clearance_weight: w_clear per m² of α-ball violation (0: no buffer term).
        alpha, margin: the buffer's level and the clearance asked beyond it (m).
        to_go_weight: w_to_go (0: no cost to go; > 0 needs ``ImaginedParams.to_go``).
        guide_weight: w_guide (0: no guide; > 0 needs ``ImaginedParams.guide``).
    """

    world_model: Callable[[Any, jax.Array], tuple[jax.Array, jax.Array, jax.Array]]
    config: ScoreConfig = IMAGINED_CONFIG
    risk_weight: float = 1.0
    goal_weight: float = 10.0
    effort_weight: float = 1.0
    clearance_weight: float = 0.0
    alpha: float = 0.1
    margin: float = 0.0
    to_go_weight: float = 0.0
    guide_weight: float = 0.0

    def __post_init__(self):
        if not callable(self.world_model):
            raise TypeError(f"world_model must be a function, got {self.world_model!r}")
        if not 0 < self.alpha < 1:
            raise ValueError(f"ImaginedCost.alpha must be in (0, 1), got {self.alpha!r}")
        names = ("risk_weight", "goal_weight", "effort_weight", "clearance_weight", "margin")
        for name in (*names, "to_go_weight", "guide_weight"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not 0 <= v < np.inf:
                raise ValueError(f"ImaginedCost.{name} must be a finite number ≥ 0, got {v!r}")

    def values(self, params: ImaginedParams, controls: jax.Array) -> dict:
        """The imagined frames' risk ``[T]`` and trajectory value, and the held path."""
        features, depth, position = self.world_model(params.scene, controls)
        batch = FrameBatch(
            features[None], depth[None], params.held, params.intrinsics, position[None, :, None]
        )
        fields = None
        if self.clearance_weight > 0:  # the cells' fields once, for the value and the balls
            fields = self.fields(params, features, depth)
        result = score(
            params.bundle, batch, self.config, curves=params.curves, index=params.index,
            fields=fields,
        )  # fmt: skip
        out = dict(
            frame_values=result.frame_values[0, :, 0],
            value=result.trajectory_values[0, 0],
            position=position,
        )
        if self.clearance_weight > 0:
            out["clearance"] = self.clearance(params, features, depth, position, fields)
        return out

    def fields(self, params: ImaginedParams, features, depth):
        """The imagined frames' cell fields ``[T, h, w]``: the
        :func:`~jaxrisk.core.stages.grid_cells` of their sound grids, as
        :func:`~jaxrisk.core.score.score` reads them."""
        bundle, config = params.bundle, self.config
        grids, _, _ = sound_grids(features, *depth.shape[1:])
        curves = params.curves
        if curves is None:
            curves = centroid_curves(bundle, params.held, config)
        return grid_cells(bundle, params.held, grids, config, None, curves, params.index)

    def clearance(
        self, params: ImaginedParams, features, depth, position, fields=None
    ) -> jax.Array:
        """``[T]``: each step's clearance to the α-balls of its imagined frame (metres;
        +inf where the frame has no ball; a ball whose margin holds the goal counts
        ``margin`` further away). ``fields``: the frames' :meth:`fields` if already
        computed."""
        bundle, config = params.bundle, self.config
        _, _, usable = sound_grids(features, *depth.shape[1:])
        if fields is None:
            fields = self.fields(params, features, depth)
        steps, h, w = fields.prior.shape[:3]

        def frame(ctrl, prior, depth, valid, x):  # one step: [h, w, m, n], [h, w, m], [3]
            points, weight = cell_points(depth, params.intrinsics, valid, h, w, "euclidean")
            radius, status = radius_at(
                ctrl[:, :, 0].reshape(h * w, -1), self.alpha, bundle.model.cfg.max_distance,
                prior[:, :, 0].reshape(h * w), config.modulation, config.lam,
            )  # fmt: skip
            radius = jnp.where(status == Crossing.NEVER, 0.0, radius)
            goal = jnp.concatenate([params.goal[:2], x[2:]])  # at this step's height
            to_goal = jnp.linalg.norm(points - goal, axis=-1)
            ball = (weight > 0) & (status != Crossing.NEVER) & (to_goal >= radius)
            gap = jnp.linalg.norm(points - x, axis=-1) - jnp.where(ball, radius, 0.0)
            gap = gap + jnp.where(to_goal < radius + self.margin, self.margin, 0.0)
            return jnp.min(jnp.where(ball, gap, jnp.inf))

        return jax.vmap(frame)(fields.ctrl, fields.prior, depth, usable, position)

    def __call__(self, params: ImaginedParams, states: jax.Array, controls: jax.Array):
        del states  # the world model's positions are the ones scored
        out = self.values(params, controls)
        miss = jnp.mean(_length(out["position"][:, :2] - params.goal[:2]))
        effort = jnp.sum(controls**2)
        total = (
            self.risk_weight * out["value"] + self.goal_weight * miss + self.effort_weight * effort
        )
        if self.clearance_weight > 0:
            short = jnp.maximum(self.margin - out["clearance"], 0.0)
            total = total + self.clearance_weight * jnp.sum(short**2)
        if self.to_go_weight > 0:
            if params.to_go is None:
                raise ValueError(
                    "ImaginedCost(to_go_weight > 0) reads ImaginedParams.to_go: pass "
                    "to_go=cost_to_go(costmap, goal)"
                )
            ahead = jnp.mean(to_go_at(params.to_go, out["position"]))
            total = total + self.to_go_weight * ahead
        if self.guide_weight > 0:
            if params.guide is None:
                raise ValueError(
                    "ImaginedCost(guide_weight > 0) reads ImaginedParams.guide: pass "
                    "guide=path [L, 2] (a static map's plan, say)"
                )
            guide = jnp.asarray(params.guide)
            if guide.ndim != 2 or guide.shape[0] < 1 or guide.shape[1] < 2:
                raise ValueError(
                    f"ImaginedParams.guide must be a path [L ≥ 1, 2 or 3], got shape "
                    f"{tuple(guide.shape)}"
                )
            off = jnp.mean(_off_path(out["position"][:, :2], guide[:, :2]))
            total = total + self.guide_weight * off
        return total


def step_limit(max_step: float) -> Callable:
    """A :class:`Problem` projection: each step's displacement ``u_t`` scaled down to at most
    ``max_step`` (its first two coordinates; the held object's speed limit per step)."""

    def project(params, controls):
        del params
        length = jnp.linalg.norm(controls[..., :2], axis=-1, keepdims=True)
        return controls * jnp.minimum(1.0, max_step / jnp.maximum(length, 1e-12))

    return project


def _length(x: jax.Array) -> jax.Array:
    """‖x‖ over the last axis with a finite gradient at 0."""
    squared = jnp.sum(x**2, axis=-1)
    safe = jnp.where(squared > 0, squared, 1.0)
    return jnp.where(squared > 0, jnp.sqrt(safe), 0.0)


def _off_path(points: jax.Array, path: jax.Array) -> jax.Array:
    """Distance of ``points [T, 2]`` to the polyline ``path [L, 2]`` (its segments; one
    point: the distance to it) → ``[T]``, with finite gradients on the path itself. A
    segment with a non-finite end is left out; with none left the distance is 0 (no
    guide: a corrupt path never turns a cost into NaN)."""
    if path.shape[0] == 1:
        path = jnp.concatenate([path, path])
    a, b = path[:-1], path[1:]  # [L − 1, 2]
    ok = jnp.all(jnp.isfinite(a), -1) & jnp.all(jnp.isfinite(b), -1)
    a, b = jnp.where(ok[:, None], a, 0.0), jnp.where(ok[:, None], b, 0.0)
    ab = b - a
    span = jnp.sum(ab**2, -1)
    rel = points[:, None] - a[None]  # [T, L − 1, 2]
    along = jnp.sum(rel * ab[None], -1) / jnp.where(span > 0, span, 1.0)[None]
    near = a[None] + jnp.clip(along, 0.0, 1.0)[..., None] * ab[None]
    off = jnp.min(jnp.where(ok[None], _length(points[:, None] - near), jnp.inf), axis=-1)
    return jnp.where(jnp.isfinite(off), off, 0.0)


def imagined_problem(
    world_model: Callable,
    config: ScoreConfig = IMAGINED_CONFIG,
    max_step: float | None = None,
    **weights,
):
    """The :class:`Problem` of moving the held object by controls ``[T, d]`` (displacements
    per step, states = planned positions) at the cost :class:`ImaginedCost` (``weights``:
    its ``risk_weight``, ``goal_weight``, ``effort_weight``, ``clearance_weight``,
    ``alpha``, ``margin``, ``to_go_weight``, ``guide_weight``); ``max_step`` (metres): the
    longest step a candidate may take (:func:`step_limit`; None: unlimited)."""
    if max_step is not None and not (isinstance(max_step, int | float) and 0 < max_step < np.inf):
        raise ValueError(f"max_step must be a number of metres > 0 or None, got {max_step!r}")
    return Problem(
        cost=ImaginedCost(world_model, config, **weights),
        dynamics=integrator(1.0),
        project=None if max_step is None else step_limit(max_step),
    )


def paced(path, step: float, count: int) -> np.ndarray:
    """``count + 1`` positions along ``path [P, d]`` ``step`` apart by arc length in its
    first two coordinates (its end held once reached): a planned path executed at one
    step per time step, to set beside a loop's."""
    path = np.asarray(path, np.float64)
    seg = np.linalg.norm(np.diff(path[:, :2], axis=0), axis=-1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    at = np.minimum(step * np.arange(count + 1), s[-1])
    return np.stack([np.interp(at, s, path[:, d]) for d in range(path.shape[1])], -1)


@functools.lru_cache(maxsize=16)
def _jitted(planner):
    """One jitted ``planner.plan`` per planner's settings (loops reuse its programs)."""
    return jax.jit(planner.plan)


@dataclass(frozen=True)
class LoopStep:
    """One step of :func:`receding_horizon`: the action executed and what the plan cost."""

    action: np.ndarray
    plan: PlanResult
    seconds: float


def receding_horizon(
    planner,
    problem: Problem,
    params: ImaginedParams,
    x0,
    controls,
    key: jax.Array,
    act: Callable[[Any, np.ndarray], tuple[Any, np.ndarray, bool]],
    steps: int,
    ahead: np.ndarray | None = None,
) -> list[LoopStep]:
    """Plan, execute the first action, observe, repeat: the closed loop.

    Args:
        planner: :class:`~jaxrisk.plan.sampling.MPPI` or :class:`~jaxrisk.plan.sampling.CEM`.
        problem: :func:`imagined_problem` (or any problem with these params).
        params: the params of the first plan.
        x0: the held object's position now (the state the plan starts from).
        controls: ``[T, d]`` the first plan's initial controls.
        key: PRNG key, folded with the step number for each plan.
        act: ``act(scene, action) -> (scene, x, done)``: executes one action in the real
            (or simulated) world and returns what is observed next — the world model's new
            scene, the held object's position — and whether to stop.
        steps: the most actions to execute.
        ahead: ``[L, d]`` controls a longer plan would take from ``x0`` (a global plan paced
            at one step per time step, say): each next plan starts from the rest of the last
            one and then ``ahead``'s control ``T`` steps further on (zero past its end), so
            the loop's nominal follows it beyond the horizon. None: the last action again.

    Returns:
        One :class:`LoopStep` per executed action (its plan's wall time included: the
        first one compiles).
    """
    plan = _jitted(planner)
    out = []
    controls = jnp.asarray(controls, jnp.float32)
    if ahead is not None:
        ahead = np.asarray(ahead, np.float32)
        if ahead.ndim != 2 or ahead.shape[0] < 1 or ahead.shape[1] != controls.shape[-1]:
            raise ValueError(
                f"ahead must be controls [L ≥ 1, {controls.shape[-1]}], got shape {ahead.shape}"
            )
        ahead = np.where(np.isfinite(ahead), ahead, 0.0)  # a corrupt step: stand still
    horizon = controls.shape[0]
    for step in range(steps):
        start = time.perf_counter()
        result = plan(problem, params, x0, controls, jax.random.fold_in(key, step))
        jax.block_until_ready(result.controls)
        seconds = time.perf_counter() - start
        action = np.asarray(result.controls[0])
        scene, x0, done = act(params.scene, action)
        out.append(LoopStep(action, result, seconds))
        if done:
            break
        params = replace(params, scene=scene)
        # the rest of this plan, then its last action again (or ``ahead``'s): the next
        # plan's start
        last = result.controls[-1:]
        if ahead is not None:
            at = step + horizon
            last = jnp.asarray(ahead[at : at + 1] if at < len(ahead) else np.zeros_like(ahead[:1]))
        controls = jnp.concatenate([result.controls[1:], last])
    return out

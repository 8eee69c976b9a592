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
learned model's JAX function; a PyTorch one through ``jax.pure_callback``).

    problem = imagined_problem(world_model)
    plan = jax.jit(MPPI(samples=256, iterations=2).plan)(problem, params, x0, controls, key)
"""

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
from jaxrisk.core.score import score
from jaxrisk.core.values import FrameQuantile
from jaxrisk.plan.problem import PlanResult, Problem, integrator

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
    """

    bundle: ModelBundle
    held: HeldObjects
    scene: Any
    goal: jax.Array
    intrinsics: jax.Array
    curves: jax.Array | None = None


@jax.tree_util.register_static
@dataclass(frozen=True)
class ImaginedCost:
    """J = w_risk · V(imagined frames) + w_goal · ‖p_T − goal‖² + w_effort · Σ‖u_t‖².

    V is the risk field's trajectory value of the candidate's imagined frames (``config``'s
    frame and trajectory statistics); p_T the held position the world model gives for the
    last step (metres); u the controls (metres per step).

    Attributes:
        world_model: ``(scene, controls[T, d]) -> (features, depth, held_position)``.
        config: how imagined frames are scored (default :data:`IMAGINED_CONFIG`).
        risk_weight, goal_weight, effort_weight: the terms' weights.
    """

    world_model: Callable[[Any, jax.Array], tuple[jax.Array, jax.Array, jax.Array]]
    config: ScoreConfig = IMAGINED_CONFIG
    risk_weight: float = 1.0
    goal_weight: float = 10.0
    effort_weight: float = 1.0

    def __post_init__(self):
        if not callable(self.world_model):
            raise TypeError(f"world_model must be a function, got {self.world_model!r}")
        for name in ("risk_weight", "goal_weight", "effort_weight"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not 0 <= v < np.inf:
                raise ValueError(f"ImaginedCost.{name} must be a finite number ≥ 0, got {v!r}")

    def values(self, params: ImaginedParams, controls: jax.Array) -> dict:
        """The imagined frames' risk ``[T]`` and trajectory value, and the held path."""
        features, depth, position = self.world_model(params.scene, controls)
        batch = FrameBatch(
            features[None], depth[None], params.held, params.intrinsics, position[None, :, None]
        )
        result = score(params.bundle, batch, self.config, curves=params.curves)
        return dict(
            frame_values=result.frame_values[0, :, 0],
            value=result.trajectory_values[0, 0],
            position=position,
        )

    def __call__(self, params: ImaginedParams, states: jax.Array, controls: jax.Array):
        del states  # the world model's positions are the ones scored
        out = self.values(params, controls)
        miss = jnp.sum((out["position"][-1, :2] - params.goal[:2]) ** 2)
        effort = jnp.sum(controls**2)
        return (
            self.risk_weight * out["value"] + self.goal_weight * miss + self.effort_weight * effort
        )


def imagined_problem(world_model: Callable, config: ScoreConfig = IMAGINED_CONFIG, **weights):
    """The :class:`Problem` of moving the held object by controls ``[T, d]`` (displacements
    per step, states = planned positions) at the cost :class:`ImaginedCost`."""
    return Problem(cost=ImaginedCost(world_model, config, **weights), dynamics=integrator(1.0))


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

    Returns:
        One :class:`LoopStep` per executed action (its plan's wall time included: the
        first one compiles).
    """
    plan = jax.jit(planner.plan)
    out = []
    controls = jnp.asarray(controls, jnp.float32)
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
        # the rest of this plan, then its last action again: the next plan's start
        controls = jnp.concatenate([result.controls[1:], result.controls[-1:]])
    return out

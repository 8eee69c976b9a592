"""``plan_path``: a held object from start to goal through a risk map, checked and jitted.

The checked entry point beside the pure planners, as :func:`~jaxrisk.build_risk_map` is
beside :func:`~jaxrisk.maps.riskmap.build_risk_map_unchecked`: start and goal must be
finite and inside the map's bounds, the held index must exist, and the program is compiled
once per planner, cost and horizon (a new map of the same size, start, goal or key reuses
it).
"""

import dataclasses
from functools import partial
from typing import Literal

import jax
import jax.numpy as jnp

from jaxrisk.core.budget import check_budget
from jaxrisk.core.modes import check_mode
from jaxrisk.maps.buffer import buffer_radii
from jaxrisk.maps.costmap import CostMap
from jaxrisk.maps.riskmap import RiskMap
from jaxrisk.plan.costs import (
    ClearProjection,
    PathCost,
    PathParams,
    check_endpoint,
    held_object,
    map_bounds,
)
from jaxrisk.plan.gradient import GradientPlanner
from jaxrisk.plan.problem import PlanResult, Problem, straight_line
from jaxrisk.plan.sampling import CEM, MPPI

Constraint = Literal["penalty", "projection"]
_RISKS_PER_BATCH = 2**21
Planner = MPPI | CEM | GradientPlanner


@jax.jit
def _plan(planner, problem, params, controls, key) -> PlanResult:
    return planner.plan(problem, params, params.start, controls, key)


def path_problem(
    cost: PathCost = PathCost(),
    constraint: Constraint | None = None,
    margin: float = 0.0,
) -> Problem:
    """The :class:`Problem` of a held-object path: waypoint controls, ``cost``, and the
    α-clearance as a cost ``penalty`` (needs a buffer in the params), a ``projection``, or
    neither (None)."""
    if constraint is None:
        return Problem(cost)
    check_mode("constraint", constraint, Constraint)
    if constraint == "projection":
        return Problem(cost, project=ClearProjection(margin))
    return Problem(cost)


WAYPOINT_BYTES = 12 * 24  # a candidate's waypoint: float32 xyz in ~24 arrays held at once
# (noise, controls, states, projections, gradients and the optimiser's moments)


def check_plan_budget(planner, horizon: int) -> None:
    """Refuse candidates × horizon whose rollouts would exceed the memory budget
    (:mod:`jaxrisk.core.budget`); the map's risks are costed in bounded batches."""
    count = getattr(planner, "samples", None) or getattr(planner, "restarts", 1)
    kind = "samples" if hasattr(planner, "samples") else "restarts"
    check_budget(
        f"{type(planner).__name__} {kind} {count:,} × horizon {horizon:,}",
        count * (horizon + 1) * WAYPOINT_BYTES,
        f"fewer {kind} or a shorter horizon",
    )


def plan_path(
    rmap: RiskMap,
    start,
    goal,
    *,
    planner: Planner = MPPI(),
    cost: PathCost = PathCost(),
    horizon: int = 16,
    held: int = 0,
    alpha: float | None = None,
    constraint: Constraint = "penalty",
    anchor_goal: bool = True,
    key: jax.Array | None = None,
    exact: RiskMap | None = None,
    rerank: int = 16,
) -> PlanResult:
    """Plan ``horizon`` waypoints for held object ``held`` from ``start`` to ``goal``.

    Args:
        rmap: the scene's risk map (:func:`~jaxrisk.build_risk_map`), or its costmap
            (:func:`~jaxrisk.build_costmap`: interpolated, much faster; no ``alpha``).
        start, goal: ``[3]`` world-frame positions, metres.
        planner: :class:`MPPI`, :class:`CEM` or :class:`GradientPlanner` (or any object
            with the same ``plan`` method).
        cost: the cost weights.
        horizon: T, waypoints after the start (the last should reach the goal).
        held: which of the map's held objects is carried.
        alpha: None (no clearance constraint) or α: keep out of the α-balls, by
            ``constraint``: a cost ``penalty`` or a ``projection`` of every candidate.
        anchor_goal: plan with the planner's ``anchor_end=True`` (no sampling noise on
            the last waypoint, which starts at the goal and moves only with the mean).
            A sampling planner without a ``batch_size`` costs its candidates in batches
            of ~2²¹ (waypoint, point) risks, so memory stays bounded on large maps.
        key: PRNG key (default ``jax.random.key(0)``): the same key, the same plan.
        exact: with ``rmap`` a costmap, the risk map it was built from: the two-stage
            plan — search on the costmap, then the plan and the ``rerank`` cheapest last
            candidates are costed on the exact map and the cheapest there is returned
            (its ``cost`` is the exact map's).
        rerank: how many candidates the exact map re-ranks.

    Returns:
        A :class:`PlanResult`; ``states`` ``[T, 3]`` is the path.

    Raises:
        ValueError: a start or goal that is not finite or lies outside the map's bounds
            (its points ± the likelihood range), a bad held index, horizon or option.
    """
    if not isinstance(rmap, RiskMap | CostMap):
        raise TypeError(f"rmap must be a jaxrisk.RiskMap or CostMap, got {type(rmap).__name__}")
    if alpha is not None and isinstance(rmap, CostMap):
        raise ValueError("alpha: the α-balls need the risk map's points; plan on the RiskMap")
    if not hasattr(planner, "plan"):
        raise TypeError(f"planner must be MPPI, CEM or GradientPlanner, got {planner!r}")
    if not isinstance(cost, PathCost):
        raise TypeError(f"cost must be a jaxrisk.plan.PathCost, got {type(cost).__name__}")
    if not isinstance(horizon, int) or horizon < 1:
        raise ValueError(f"horizon must be an int ≥ 1, got {horizon!r}")
    check_mode("constraint", constraint, Constraint)
    check_plan_budget(planner, horizon)
    bounds = map_bounds(rmap)
    start = check_endpoint("start", start, bounds)
    goal = check_endpoint("goal", goal, bounds)
    one = held_object(rmap, held)
    buffer = None if alpha is None else buffer_radii(one, alpha)
    problem = path_problem(cost, None if alpha is None else constraint, cost.margin)
    params = PathParams(one, jnp.asarray(start), jnp.asarray(goal), buffer)
    controls = straight_line(params.start, params.goal, horizon)
    key = jax.random.key(0) if key is None else key
    if anchor_goal and hasattr(planner, "anchor_end"):
        planner = dataclasses.replace(planner, anchor_end=True)
    if getattr(planner, "batch_size", 0) is None:  # candidates per batch: ~2²¹ point risks
        points = 1 if isinstance(one, CostMap) else max(one.size, 1)  # a costmap: 8 gathers
        batch = max(1, _RISKS_PER_BATCH // (horizon * points))
        planner = dataclasses.replace(planner, batch_size=batch)
    result = _plan(planner, problem, params, controls, key)
    if exact is None:
        return result
    if not isinstance(rmap, CostMap) or not isinstance(exact, RiskMap):
        raise TypeError("exact: the two-stage plan searches a CostMap and re-ranks on its RiskMap")
    if isinstance(rerank, bool) or not isinstance(rerank, int) or rerank < 0:
        raise ValueError(f"rerank must be an int ≥ 0, got {rerank!r}")
    on_map = PathParams(held_object(exact, held), params.start, params.goal)
    return _rerank(cost, on_map, result, min(rerank, result.samples.shape[0]))


@partial(jax.jit, static_argnums=(0, 3))
def _rerank(cost: PathCost, params: PathParams, result: PlanResult, k: int) -> PlanResult:
    """The plan and the ``k`` cheapest candidates costed on ``params``' map; the cheapest.
    Waypoint problems only (``plan_path``'s): a candidate's controls are its states."""
    finite = jnp.where(jnp.isfinite(result.sample_costs), result.sample_costs, jnp.inf)
    _, pick = jax.lax.top_k(-finite, k)
    states = jnp.concatenate([result.states[None], result.samples[pick]])  # [k + 1, T, 3]
    costs = jax.vmap(lambda s: cost(params, s, s))(states)
    costs = jnp.where(jnp.isfinite(costs), costs, jnp.inf)
    best = jnp.argmin(costs)
    return dataclasses.replace(result, controls=states[best], states=states[best], cost=costs[best])

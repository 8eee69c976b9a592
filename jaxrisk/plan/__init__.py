"""Planners on the risk field: MPPI, CEM, a gradient planner and the corridor planner.

- :mod:`jaxrisk.plan.problem` — the interface: a :class:`Problem` of pure ``cost`` /
  ``dynamics`` / ``project`` functions of a params pytree, :class:`PlanResult`;
- :mod:`jaxrisk.plan.sampling` — :class:`MPPI`, :class:`CEM`;
- :mod:`jaxrisk.plan.gradient` — :class:`GradientPlanner` (optax);
- :mod:`jaxrisk.plan.costs` — the held-object path on a risk map: :class:`PathCost`,
  :class:`PathParams`, :class:`ClearProjection`;
- :mod:`jaxrisk.plan.paths` — :func:`plan_path`, the checked entry point;
- :mod:`jaxrisk.plan.corridor` — the paper's planner: :func:`plan_corridor`, a
  smooth curve certified outside the α-balls (:mod:`~jaxrisk.plan.polytopes` polytopes,
  :mod:`~jaxrisk.plan.smooth` QP, :mod:`~jaxrisk.plan.curves`, :mod:`~jaxrisk.plan.seeds`),
  returning a :mod:`~jaxrisk.plan.corridor_result`;
- :mod:`jaxrisk.plan.outcome` — what a plan's outputs show: per-step values and clearance.
"""

from jaxrisk.plan.corridor import CorridorPlan, CorridorPlanner, plan_corridor
from jaxrisk.plan.costs import ClearProjection, PathCost, PathParams, held_object, map_bounds
from jaxrisk.plan.gradient import GradientPlanner
from jaxrisk.plan.paths import path_problem, plan_path
from jaxrisk.plan.problem import (
    PlanResult,
    Problem,
    integrator,
    rollout,
    rollout_cost,
    straight_line,
    summed,
    waypoints,
)
from jaxrisk.plan.sampling import CEM, MPPI
from jaxrisk.plan.smooth import CurveConfig

__all__ = [
    "CEM",
    "ClearProjection",
    "CorridorPlan",
    "CorridorPlanner",
    "CurveConfig",
    "GradientPlanner",
    "MPPI",
    "PathCost",
    "PathParams",
    "PlanResult",
    "Problem",
    "held_object",
    "integrator",
    "map_bounds",
    "path_problem",
    "plan_corridor",
    "plan_path",
    "rollout",
    "rollout_cost",
    "straight_line",
    "summed",
    "waypoints",
]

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
- :mod:`jaxrisk.plan.outcome` — what a plan's outputs show: per-step values and clearance;
- :mod:`jaxrisk.plan.imagined` — planning on a world model's imagined frames:
  :class:`ImaginedCost`, :func:`imagined_problem` (with :func:`step_limit`, a speed
  limit), :func:`receding_horizon` (the loop), :func:`paced` (a planned path executed
  at the loop's pace);
- :mod:`jaxrisk.plan.to_go` — :func:`cost_to_go` on a 2-D costmap (:class:`CostToGo`,
  read by :func:`to_go_at`): the goal's distance along the way round the hazards.
"""

from typing import TYPE_CHECKING

from jaxrisk._exports import lazy_exports

if TYPE_CHECKING:  # what type checkers and IDEs see; at run time names load on first use
    from jaxrisk.plan.corridor import CorridorPlan as CorridorPlan
    from jaxrisk.plan.corridor import CorridorPlanner as CorridorPlanner
    from jaxrisk.plan.corridor import plan_corridor as plan_corridor
    from jaxrisk.plan.costs import ClearProjection as ClearProjection
    from jaxrisk.plan.costs import PathCost as PathCost
    from jaxrisk.plan.costs import PathParams as PathParams
    from jaxrisk.plan.costs import held_object as held_object
    from jaxrisk.plan.costs import map_bounds as map_bounds
    from jaxrisk.plan.gradient import GradientPlanner as GradientPlanner
    from jaxrisk.plan.imagined import ImaginedCost as ImaginedCost
    from jaxrisk.plan.imagined import ImaginedParams as ImaginedParams
    from jaxrisk.plan.imagined import imagined_problem as imagined_problem
    from jaxrisk.plan.imagined import paced as paced
    from jaxrisk.plan.imagined import receding_horizon as receding_horizon
    from jaxrisk.plan.imagined import step_limit as step_limit
    from jaxrisk.plan.paths import path_problem as path_problem
    from jaxrisk.plan.paths import plan_path as plan_path
    from jaxrisk.plan.problem import PlanResult as PlanResult
    from jaxrisk.plan.problem import Problem as Problem
    from jaxrisk.plan.problem import integrator as integrator
    from jaxrisk.plan.problem import rollout as rollout
    from jaxrisk.plan.problem import rollout_cost as rollout_cost
    from jaxrisk.plan.problem import straight_line as straight_line
    from jaxrisk.plan.problem import summed as summed
    from jaxrisk.plan.problem import waypoints as waypoints
    from jaxrisk.plan.sampling import CEM as CEM
    from jaxrisk.plan.sampling import MPPI as MPPI
    from jaxrisk.plan.smooth import CurveConfig as CurveConfig
    from jaxrisk.plan.to_go import CostToGo as CostToGo
    from jaxrisk.plan.to_go import cost_to_go as cost_to_go
    from jaxrisk.plan.to_go import to_go_at as to_go_at

_API = {
    "jaxrisk.plan.corridor": ("CorridorPlan", "CorridorPlanner", "plan_corridor"),
    "jaxrisk.plan.costs": (
        "ClearProjection",
        "PathCost",
        "PathParams",
        "held_object",
        "map_bounds",
    ),
    "jaxrisk.plan.gradient": ("GradientPlanner",),
    "jaxrisk.plan.imagined": (
        "ImaginedCost",
        "ImaginedParams",
        "imagined_problem",
        "paced",
        "receding_horizon",
        "step_limit",
    ),
    "jaxrisk.plan.paths": ("path_problem", "plan_path"),
    "jaxrisk.plan.to_go": ("CostToGo", "cost_to_go", "to_go_at"),
    "jaxrisk.plan.problem": (
        "PlanResult",
        "Problem",
        "integrator",
        "rollout",
        "rollout_cost",
        "straight_line",
        "summed",
        "waypoints",
    ),
    "jaxrisk.plan.sampling": ("CEM", "MPPI"),
    "jaxrisk.plan.smooth": ("CurveConfig",),
}
__getattr__, __dir__, __all__ = lazy_exports(__name__, _API)

"""What a planner optimises: pure dynamics and cost functions, and what it returns.

In the style of trajax and hydrax: a :class:`Problem` is a static bundle of pure functions
of ``(params, ...)``, where ``params`` is any pytree (the risk map, the start and goal, a
world model's weights) passed at call time, so a new map or goal is new data, not a new
program. The planners (:mod:`jaxrisk.plan.sampling`, :mod:`jaxrisk.plan.gradient`) never
jit themselves; the caller does::

    result = jax.jit(MPPI().plan)(problem, params, x0, controls, key)

Controls are ``[T, d]``; states any array shape ``[T, ...]`` produced by
``dynamics(params, x, u, t)``. The default dynamics are :func:`waypoints` (the state *is*
the control: the planner chooses held-object positions directly).
"""

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
from jax import lax


def waypoints(params: Any, x: jax.Array, u: jax.Array, t: jax.Array) -> jax.Array:
    """x_{t+1} = u_t: the controls are the positions themselves."""
    del params, x, t
    return u


def integrator(dt: float) -> Callable:
    """x_{t+1} = x_t + dt · u_t: controls are velocities (m/s for positions)."""

    def step(params: Any, x: jax.Array, u: jax.Array, t: jax.Array) -> jax.Array:
        del params, t
        return x + dt * u

    return step


@jax.tree_util.register_static
@dataclass(frozen=True)
class Problem:
    """A planning problem: pure functions only (static: hashed by identity).

    Attributes:
        cost: ``cost(params, states[T, ...], controls[T, d]) -> []``, the cost of one
            rollout (lower is better). Trajectory-level, so a risk statistic over frames
            fits; :func:`summed` builds one from per-step terms.
        dynamics: ``dynamics(params, x, u, t) -> x'`` (default :func:`waypoints`), e.g. a
            world model's step function.
        project: optional ``project(params, controls[T, d]) -> controls``: a projection
            onto the feasible set, applied to every candidate before its rollout (e.g.
            :func:`~jaxrisk.plan.costs.project_clear` out of the α-balls).
    """

    cost: Callable[[Any, jax.Array, jax.Array], jax.Array]
    dynamics: Callable[[Any, jax.Array, jax.Array, jax.Array], jax.Array] = waypoints
    project: Callable[[Any, jax.Array], jax.Array] | None = None

    def __post_init__(self):
        for name in ("cost", "dynamics"):
            if not callable(getattr(self, name)):
                raise TypeError(f"Problem.{name} must be a function, got {getattr(self, name)!r}")
        if self.project is not None and not callable(self.project):
            raise TypeError(f"Problem.project must be a function or None, got {self.project!r}")


def summed(
    step_cost: Callable[[Any, jax.Array, jax.Array, jax.Array], jax.Array],
    terminal_cost: Callable[[Any, jax.Array], jax.Array] | None = None,
) -> Callable[[Any, jax.Array, jax.Array], jax.Array]:
    """A trajectory cost Σ_t ℓ(params, x_t, u_t, t) + ℓ_T(params, x_T) from per-step terms."""

    def cost(params, states, controls):
        steps = jnp.arange(controls.shape[0])
        per_step = jax.vmap(lambda x, u, t: step_cost(params, x, u, t))
        total = jnp.sum(per_step(states, controls, steps))
        if terminal_cost is not None:
            total = total + terminal_cost(params, states[-1])
        return total

    return cost


def rollout(problem: Problem, params: Any, x0: jax.Array, controls: jax.Array) -> jax.Array:
    """States ``[T, ...]`` after each control: x_{t+1} = dynamics(params, x_t, u_t, t)."""

    def step(x, ut):
        u, t = ut
        x = problem.dynamics(params, x, u, t)
        return x, x

    _, states = lax.scan(step, x0, (controls, jnp.arange(controls.shape[0])))
    return states


def rollout_cost(problem: Problem, params: Any, x0: jax.Array, controls: jax.Array) -> dict:
    """Project (if the problem does), roll out and cost one control sequence.

    A non-finite cost becomes +inf, so a corrupt rollout never looks better than any other.
    """
    if problem.project is not None:
        controls = problem.project(params, controls)
    states = rollout(problem, params, x0, controls)
    cost = problem.cost(params, states, controls)
    return dict(controls=controls, states=states, cost=finite_or_inf(cost))


def finite_or_inf(cost: jax.Array) -> jax.Array:
    """+inf where the cost is NaN or ±inf (−inf too: an unbounded-below cost is a bug)."""
    cost = jnp.asarray(cost, jnp.float32)
    return jnp.where(jnp.isfinite(cost), cost, jnp.inf)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class PlanResult:
    """A planner's output (a pytree).

    Attributes:
        controls: ``[T, d]`` the best control sequence found.
        states: ``[T, ...]`` its rollout.
        cost: ``[]`` its cost (+inf if no candidate had a finite cost).
        history: ``[iterations]`` best cost so far after each iteration.
        samples: ``[S, T, ...]`` the last iteration's candidate rollouts (MPPI/CEM) or
            every restart's final rollout (gradient), for pictures and diagnostics.
        sample_costs: ``[S]`` their costs.
    """

    controls: jax.Array
    states: jax.Array
    cost: jax.Array
    history: jax.Array
    samples: jax.Array
    sample_costs: jax.Array


def straight_line(start: jax.Array, goal: jax.Array, horizon: int) -> jax.Array:
    """``horizon`` evenly spaced waypoints ``[T, d]`` from just after ``start`` to ``goal``."""
    s = jnp.arange(1, horizon + 1, dtype=jnp.float32) / horizon
    return start + s[:, None] * (goal - start)


def knot_basis(horizon: int, knots: int | None, anchor_end: bool = False) -> jax.Array:
    """``[T, K]`` linear interpolation from K knots to T steps (identity when K is None or ≥ T).

    Planners perturb the K knot values and interpolate, so candidate paths are smooth
    rather than jittered step by step. ``anchor_end``: one more knot at the last step,
    held at zero (dropped), so the last step is never perturbed: for goal-reaching
    problems, where noise at the end only moves candidates off the goal.
    """
    extra = int(anchor_end)
    if knots is None or knots + extra >= horizon:
        basis = jnp.eye(horizon, dtype=jnp.float32)
    else:
        k = knots + extra
        at = jnp.linspace(0.0, k - 1.0, horizon)
        lo = jnp.clip(jnp.floor(at), 0, k - 2).astype(jnp.int32)
        frac = at - lo
        rows = jnp.arange(horizon)
        basis = jnp.zeros((horizon, k), jnp.float32)
        basis = basis.at[rows, lo].add(1.0 - frac)
        basis = basis.at[rows, lo + 1].add(frac)
    return basis[:, :-1] if anchor_end else basis

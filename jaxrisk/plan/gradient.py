"""A gradient planner: optax on the cost of a few restarts at once.

Each restart (restart 0 the initial controls themselves, the others smooth knot
perturbations of them) follows ``jax.grad`` of the problem's cost with an optax optimiser
for ``steps`` steps, projected after every step when the problem has a projection. A
non-finite gradient leaves that restart where it is for the step. The result is the
cheapest sequence any restart reached at any step. Use a smooth cost: the mean, the
smooth quantile (:class:`~jaxrisk.core.values.FrameSmoothQuantile`) or the soft max over the map.
"""

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import optax
from jax import lax

from jaxrisk.plan.problem import (
    PlanResult,
    Problem,
    finite_or_inf,
    knot_basis,
    rollout,
    rollout_cost,
)
from jaxrisk.plan.sampling import check_fields, is_count, is_knots


@jax.tree_util.register_static
@dataclass(frozen=True)
class GradientPlanner:
    """Adam (or any optax optimiser, via ``optimizer``) on the cost, from several restarts.

    Attributes:
        steps: optimiser steps per restart.
        learning_rate: Adam's step size, in control units (metres for waypoints).
        restarts: optimisation runs from perturbed initial sequences (vmapped).
        noise: standard deviation of the restarts' knot perturbations.
        knots: knots of those perturbations (None: per step).
        anchor_end: restarts keep the last step (goal-reaching problems).
        optimizer: an optax transformation to use instead of Adam (static; its functions
            are hashed by identity, so build it once).
    """

    steps: int = 100
    learning_rate: float = 0.01
    restarts: int = 4
    noise: float = 0.1
    knots: int | None = 4
    anchor_end: bool = False
    optimizer: optax.GradientTransformation | None = None

    def __post_init__(self):
        check_fields(
            "GradientPlanner",
            steps=(self.steps, is_count, "an int ≥ 1"),
            learning_rate=(self.learning_rate, lambda x: x > 0, "> 0"),
            restarts=(self.restarts, is_count, "an int ≥ 1"),
            noise=(self.noise, lambda x: x >= 0, "≥ 0"),
            knots=(self.knots, is_knots, "None or an int ≥ 2"),
        )

    def plan(self, problem: Problem, params: Any, x0, controls, key) -> PlanResult:
        """Optimise ``controls`` ``[T, d]`` from state ``x0``; pure, jittable, key-deterministic."""
        controls = jnp.asarray(controls, jnp.float32)
        horizon, dims = controls.shape
        basis = knot_basis(horizon, self.knots, self.anchor_end)
        z = jax.random.normal(key, (self.restarts, basis.shape[1], dims)) * self.noise
        inits = controls + jnp.einsum("tk,rkd->rtd", basis, z.at[0].set(0.0))
        opt = self.optimizer or optax.adam(self.learning_rate)

        def loss(u):
            if problem.project is not None:
                u = problem.project(params, u)
            return problem.cost(params, rollout(problem, params, x0, u), u)

        def descend(u0):
            first = rollout_cost(problem, params, x0, u0)
            best = dict(controls=first["controls"], cost=first["cost"])

            def step(carry, _):
                u, state, best = carry
                value, grad = jax.value_and_grad(loss)(u)
                ok = jnp.all(jnp.isfinite(grad))
                updates, new_state = opt.update(jnp.where(ok, grad, 0.0), state, u)
                new_u = jnp.where(ok, optax.apply_updates(u, updates), u)
                if problem.project is not None:
                    new_u = problem.project(params, new_u)
                state = jax.tree_util.tree_map(lambda n, o: jnp.where(ok, n, o), new_state, state)
                cost = finite_or_inf(value)  # the cost of u (before this step)
                better = cost < best["cost"]
                best = dict(
                    controls=jnp.where(better, _projected(problem, params, u), best["controls"]),
                    cost=jnp.where(better, cost, best["cost"]),
                )
                return (new_u, state, best), best["cost"]

            (u, _, best), history = lax.scan(step, (u0, opt.init(u0), best), length=self.steps)
            last = rollout_cost(problem, params, x0, u)
            better = last["cost"] < best["cost"]
            controls = jnp.where(better, last["controls"], best["controls"])
            cost = jnp.where(better, last["cost"], best["cost"])
            return controls, cost, history.at[-1].set(cost)

        controls, costs, history = jax.vmap(descend)(inits)
        pick = jnp.argmin(costs)
        states = jax.vmap(lambda u: rollout(problem, params, x0, u))(controls)
        return PlanResult(
            controls=controls[pick],
            states=states[pick],
            cost=costs[pick],
            history=jnp.min(history, axis=0),
            samples=states,
            sample_costs=costs,
        )


def _projected(problem: Problem, params, u):
    return u if problem.project is None else problem.project(params, u)

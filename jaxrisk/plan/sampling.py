"""Sampling planners: MPPI and the cross-entropy method, each one ``lax.scan`` of iterations.

Every iteration draws ``samples`` candidates around the current control sequence — noise
on ``knots`` knots, linearly interpolated over the horizon, so candidates are smooth —
projects and rolls them out and costs them all at once (``vmap``; ``batch_size`` bounds
memory with ``lax.map``). Candidate 0 is always the current mean itself, so an
iteration never loses the best sequence it started from, and the result is the cheapest
candidate seen over all iterations. Keys are split once per iteration from the key given:
the same key gives the same plan.
"""

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
from jax import lax

from jaxrisk.plan.problem import PlanResult, Problem, knot_basis, rollout_cost


def check_fields(name: str, **fields) -> None:
    for key, (value, ok, want) in fields.items():
        if not ok(value):
            raise ValueError(f"{name}.{key} must be {want}, got {value!r}")


def is_count(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool) and x >= 1


def is_knots(x) -> bool:
    return x is None or (is_count(x) and x >= 2)


def rollout_costs(problem: Problem, params: Any, x0, controls, batch_size: int | None) -> dict:
    """:func:`rollout_cost` of candidates ``[N, T, d]``: controls, states, cost ``[N]``."""
    one = lambda u: rollout_cost(problem, params, x0, u)  # noqa: E731
    if batch_size is None or batch_size >= controls.shape[0]:
        return jax.vmap(one)(controls)
    return lax.map(one, controls, batch_size=batch_size)


def _noise(key, shape, basis, scale) -> jax.Array:
    """Smooth noise ``[N, T, d]``: ``scale`` × knot values ``[N, K, d]``, interpolated."""
    z = jax.random.normal(key, (shape[0], basis.shape[1], shape[2])) * scale
    eps = jnp.einsum("tk,nkd->ntd", basis, z)
    return eps.at[0].set(0.0)


def _best(best: dict, out: dict) -> dict:
    """The cheaper of the best-so-far and this iteration's cheapest candidate."""
    i = jnp.argmin(out["cost"])
    better = out["cost"][i] < best["cost"]
    return jax.tree_util.tree_map(
        lambda b, o: jnp.where(better, o[i], b), best, {k: out[k] for k in best}
    )


def _start(problem, params, x0, controls) -> dict:
    first = rollout_cost(problem, params, x0, controls)
    return {k: first[k] for k in ("controls", "states", "cost")}


def _finish(problem, params, x0, mean, best: dict, history, outs: dict) -> PlanResult:
    """The final mean against the best candidate seen; the last iteration's samples."""
    final = rollout_cost(problem, params, x0, mean)
    best = _best(best, jax.tree_util.tree_map(lambda x: x[None], final))
    last = jax.tree_util.tree_map(lambda x: x[-1], outs)
    return PlanResult(
        controls=best["controls"],
        states=best["states"],
        cost=best["cost"],
        history=history.at[-1].set(best["cost"]),
        samples=last["states"],
        sample_costs=last["cost"],
    )


def _check_sampler(name: str, planner, **fields) -> None:
    """The settings MPPI and CEM share, and their own ``fields``."""
    check_fields(
        name,
        samples=(planner.samples, lambda x: is_count(x) and x >= 2, "an int ≥ 2"),
        iterations=(planner.iterations, is_count, "an int ≥ 1"),
        noise=(planner.noise, lambda x: x > 0, "> 0"),
        knots=(planner.knots, is_knots, "None or an int ≥ 2"),
        batch_size=(planner.batch_size, lambda x: x is None or is_count(x), "None or ≥ 1"),
        **fields,
    )


@jax.tree_util.register_static
@dataclass(frozen=True)
class MPPI:
    """Model-predictive path integral: a softmin-weighted mean of noisy candidates.

    u ← Σᵢ wᵢ uᵢ with wᵢ ∝ exp(−(Jᵢ − minⱼ Jⱼ) / λ).

    Attributes:
        samples: candidates per iteration (N).
        iterations: updates of the mean.
        noise: standard deviation of the knot noise, in control units (metres for
            :func:`~jaxrisk.plan.problem.waypoints`).
        temperature: λ, in cost units: smaller is greedier.
        knots: noise knots over the horizon (None: independent noise per step).
        decay: noise multiplier per iteration (1: constant).
        anchor_end: no noise on the last step (goal-reaching: it moves with the mean).
        batch_size: candidates costed together (None: all N).
    """

    samples: int = 256
    iterations: int = 10
    noise: float = 0.1
    temperature: float = 0.01
    knots: int | None = 4
    decay: float = 0.9
    anchor_end: bool = False
    batch_size: int | None = None

    def __post_init__(self):
        _check_sampler(
            "MPPI",
            self,
            temperature=(self.temperature, lambda x: x > 0, "> 0"),
            decay=(self.decay, lambda x: 0 < x <= 1, "in (0, 1]"),
        )

    def plan(self, problem: Problem, params: Any, x0, controls, key) -> PlanResult:
        """Optimise ``controls`` ``[T, d]`` from state ``x0``; pure, jittable, key-deterministic."""
        controls = jnp.asarray(controls, jnp.float32)
        horizon, dims = controls.shape
        basis = knot_basis(horizon, self.knots, self.anchor_end)
        best = _start(problem, params, x0, controls)

        def iteration(carry, inputs):
            mean, best = carry
            key, scale = inputs
            eps = _noise(key, (self.samples, horizon, dims), basis, scale)
            out = rollout_costs(problem, params, x0, mean + eps, self.batch_size)
            cost = out["cost"]
            finite = jnp.isfinite(cost)
            low = jnp.min(jnp.where(finite, cost, jnp.inf))
            logits = jnp.where(finite, -(cost - low) / self.temperature, -jnp.inf)
            w = jax.nn.softmax(logits)
            w = jnp.where(jnp.any(finite), w, 0.0)
            new = jnp.einsum("n,ntd->td", w, out["controls"])
            mean = jnp.where(jnp.any(finite), new, mean)
            best = _best(best, out)
            return (mean, best), (best["cost"], out)

        keys = jax.random.split(key, self.iterations)
        scales = self.noise * self.decay ** jnp.arange(self.iterations, dtype=jnp.float32)
        (mean, best), (history, outs) = lax.scan(iteration, (controls, best), (keys, scales))
        return _finish(problem, params, x0, mean, best, history, outs)


@jax.tree_util.register_static
@dataclass(frozen=True)
class CEM:
    """Cross-entropy method: refit a Gaussian over knot offsets to the elite candidates.

    Attributes:
        samples: candidates per iteration (N).
        iterations: refits.
        elites: candidates kept per iteration (the cheapest).
        noise: initial standard deviation of the knot offsets (control units).
        min_noise: floor of the standard deviation.
        smoothing: weight of the new mean and deviation (1: no memory).
        knots: noise knots over the horizon (None: per step).
        anchor_end: no noise on the last step (goal-reaching: it moves with the mean).
        batch_size: candidates costed together (None: all N).
    """

    samples: int = 256
    iterations: int = 10
    elites: int = 16
    noise: float = 0.1
    min_noise: float = 0.002
    smoothing: float = 0.8
    knots: int | None = 4
    anchor_end: bool = False
    batch_size: int | None = None

    def __post_init__(self):
        _check_sampler(
            "CEM",
            self,
            elites=(self.elites, lambda x: is_count(x) and x <= self.samples, "in [1, N]"),
            min_noise=(self.min_noise, lambda x: 0 <= x <= self.noise, "in [0, noise]"),
            smoothing=(self.smoothing, lambda x: 0 < x <= 1, "in (0, 1]"),
        )

    def plan(self, problem: Problem, params: Any, x0, controls, key) -> PlanResult:
        """Optimise ``controls`` ``[T, d]`` from state ``x0``; pure, jittable, key-deterministic."""
        controls = jnp.asarray(controls, jnp.float32)
        horizon, dims = controls.shape
        basis = knot_basis(horizon, self.knots, self.anchor_end)
        best = _start(problem, params, x0, controls)
        std = jnp.full((basis.shape[1], dims), self.noise, jnp.float32)
        a = self.smoothing

        def iteration(carry, key):
            mean, std, best = carry
            z = jax.random.normal(key, (self.samples, *std.shape)) * std
            z = z.at[0].set(0.0)
            out = rollout_costs(
                problem, params, x0, mean + jnp.einsum("tk,nkd->ntd", basis, z), self.batch_size
            )
            _, elite = lax.top_k(-out["cost"], self.elites)  # +inf costs sort last
            new_mean = jnp.mean(out["controls"][elite], axis=0)
            new_std = jnp.std(z[elite], axis=0)
            ok = jnp.isfinite(out["cost"][elite[0]])
            mean = jnp.where(ok, a * new_mean + (1 - a) * mean, mean)
            std = jnp.where(ok, jnp.maximum(a * new_std + (1 - a) * std, self.min_noise), std)
            best = _best(best, out)
            return (mean, std, best), (best["cost"], out)

        keys = jax.random.split(key, self.iterations)
        (mean, _, best), (history, outs) = lax.scan(iteration, (controls, std, best), keys)
        return _finish(problem, params, x0, mean, best, history, outs)

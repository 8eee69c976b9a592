"""A corridor plan: what :func:`~jaxrisk.plan.corridor.plan_corridor` returns,
the certificate of a curve, and the curve's samples in SI units.
"""

from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from jaxrisk.core.bezier import bernstein_basis
from jaxrisk.maps.query import map_trajectory_values
from jaxrisk.maps.riskmap import RiskMap
from jaxrisk.plan.curves import at_times
from jaxrisk.plan.polytopes import Balls, Corridor, hull_bound, point_clearance
from jaxrisk.plan.problem import PlanResult
from jaxrisk.plan.seeds import clearance_at

CERTIFY_SAMPLES = 64  # curve samples per piece for the sampled clearance


@dataclass(frozen=True)
class CorridorPlan:
    """A corridor plan (host arrays).

    Attributes:
        result: the curve as a :class:`PlanResult`: ``states [S, 3]`` at S evenly timed
            points after the start (the last is the goal), ``cost`` its jerk energy,
            ``samples [1, S + 1, 3]`` the seed path.
        ctrl: ``[S, n + 1, 3]`` the Bézier control points (world frame, metres).
        durations: ``[S]`` seconds per piece.
        seed: ``[S + 1, 3]`` the seed path; ``seed_kind``: ``line``, ``search`` or
            ``stay`` (start = goal).
        corridor: the polytopes (:class:`~jaxrisk.plan.polytopes.Corridor`).
        samples: the curve every ``dt`` seconds: ``time [N]``, ``position``,
            ``velocity``, ``acceleration`` ``[N, 3]`` (SI units).
        alpha, margin: what the curve keeps out of.
        clearance_sampled: min over the curve sampled 64 times per piece of the exact
            clearance to the union of balls (metres).
        clearance_bound: the convex-hull lower bound on the continuous curve's clearance
            (≥ margin when certified).
        certified: the hull bound is ≥ 0 (every point of the curve is outside every ball).
        jerk: ∫ ‖x'''‖² dt in m²/s⁵; ``length`` in metres; ``risk``: the map's trajectory
            value of ``result.states``.
        converged, iterations: of the QP.
        start, goal: as planned (after ``snap``).
    """

    result: PlanResult
    ctrl: np.ndarray
    durations: np.ndarray
    seed: np.ndarray
    seed_kind: str
    corridor: Corridor
    samples: dict
    alpha: float
    margin: float
    clearance_sampled: float
    clearance_bound: float
    certified: bool
    jerk: float
    length: float
    risk: float
    converged: bool
    iterations: int
    start: np.ndarray
    goal: np.ndarray
    notes: list = field(default_factory=list)


def certify(polytopes: Corridor, ctrl, balls: Balls) -> dict:
    """The clearance of a curve ``ctrl [S, n + 1, 3]`` in ``polytopes``: ``bound [S]``, the
    convex-hull lower bound per piece, and ``sampled [S]``, the exact clearance's minimum
    over 64 samples per piece. NumPy float64 in (as the planner calls it), NumPy out; JAX
    in, JAX out (pure, jittable)."""
    xp = jnp if isinstance(ctrl, jax.Array | jax.core.Tracer) else np
    n = ctrl.shape[-2] - 1
    with jax.ensure_compile_time_eval():  # a constant, also while tracing
        basis = np.asarray(bernstein_basis(jnp.linspace(0.0, 1.0, CERTIFY_SAMPLES), n + 1))
    dense = xp.einsum("mk,skd->smd", xp.asarray(basis, ctrl.dtype), ctrl)  # [S, M, 3]
    return dict(
        bound=hull_bound(polytopes, ctrl, balls),
        sampled=xp.min(point_clearance(dense, balls), axis=-1),
    )


_at_times = jax.jit(at_times)


@jax.jit
def path_map_risk(rmap: RiskMap, states: jax.Array) -> jax.Array:
    """The map's trajectory value of waypoints ``states [T, 3]`` (one held object)."""
    return map_trajectory_values(rmap, states[None, :, None]).trajectory_values[0, 0]


def curve_samples(ctrl: np.ndarray, times: np.ndarray, t: np.ndarray) -> dict:
    """The curve at times ``t`` (padded to a power of two: few programs), host arrays."""
    size = 1 << max(int(len(t) - 1).bit_length(), 3)
    padded = np.concatenate([t, np.full(size - len(t), t[-1])])
    out = jax.device_get(_at_times(jnp.asarray(ctrl), jnp.asarray(times), jnp.asarray(padded)))
    out = {k: np.asarray(v, np.float64)[: len(t)] for k, v in out.items()}
    return dict(out, time=np.asarray(t, np.float64))  # the times asked for, exactly


def curve_plan(rmap, balls, out, seed, kind, start, goal, alpha, margin, planner, notes):
    pieces = seed.shape[0] - 1
    unit = np.asarray(out["times"], np.float64)  # solve time: mean 1 per piece
    ctrl = np.asarray(out["ctrl"], np.float64)
    # the time scale that makes the curve's own mean speed `speed` (a risk-weighted curve is
    # longer than its seed: timed by the seed it would run faster than asked)
    probe = curve_samples(ctrl, unit, np.linspace(0.0, float(unit.sum()), 32 * pieces + 1))
    length = float(np.sum(np.linalg.norm(np.diff(probe["position"], axis=0), axis=-1)))
    scale = max(length, 1e-9) / (float(unit.sum()) * planner.speed)  # seconds per solve time
    times = unit * scale
    total = float(times.sum())
    t = np.append(np.arange(0.0, total, planner.dt), total)
    dense = curve_samples(ctrl, times, t)
    states = curve_samples(ctrl, times, np.linspace(0.0, total, pieces + 1))["position"][1:]
    risk = float(path_map_risk(rmap, jnp.asarray(states, jnp.float32)))
    jerk = float(out["jerk"]) / scale**5
    result = PlanResult(
        controls=jnp.asarray(states),
        states=jnp.asarray(states),
        cost=jnp.asarray(jerk, jnp.float32),
        history=jnp.asarray(out["history"]),
        samples=jnp.asarray(seed[None], jnp.float32),
        sample_costs=jnp.zeros(1, jnp.float32),
    )
    bound = float(np.min(out["bound"]))
    curve_length = float(np.sum(np.linalg.norm(np.diff(dense["position"], axis=0), axis=-1)))
    return CorridorPlan(
        result=result,
        ctrl=ctrl,
        durations=times,
        seed=seed,
        seed_kind=kind,
        corridor=jax.device_get(out["corridor"]),
        samples=dense,
        alpha=float(alpha),
        margin=margin,
        clearance_sampled=float(np.min(out["sampled"])),
        clearance_bound=bound,
        certified=bool(bound >= 0),
        jerk=jerk,
        length=curve_length,
        risk=risk,
        converged=bool(out["converged"]),
        iterations=int(out["iterations"]),
        start=start,
        goal=goal,
        notes=notes,
    )


def stay_plan(rmap, balls, x, alpha, margin, planner, notes):
    """start = goal: the curve that stays (no motion, clearance of the point itself)."""
    gap = float(clearance_at(x[None], balls)[0])
    n = planner.curve.degree
    empty = Corridor(
        np.zeros((1, 6, 3)),
        np.zeros((1, 6)),
        np.full((1, 6), -1),
        np.zeros(1),
        np.zeros(1),
        np.full(1, gap),
        np.full(1, -1),
        margin,
    )
    states = jnp.asarray(x[None], jnp.float32)
    risk = float(path_map_risk(rmap, states))
    zeros = np.zeros((1, 3))
    result = PlanResult(
        states, states, jnp.zeros((), jnp.float32), jnp.zeros(1), states[None], jnp.zeros(1)
    )
    return CorridorPlan(
        result=result,
        ctrl=np.broadcast_to(x, (1, n + 1, 3)).copy(),
        durations=np.zeros(1),
        seed=np.stack([x, x]),
        seed_kind="stay",
        corridor=empty,
        samples=dict(time=np.zeros(1), position=x[None], velocity=zeros, acceleration=zeros),
        alpha=float(alpha),
        margin=margin,
        clearance_sampled=gap,
        clearance_bound=gap,
        certified=bool(gap >= 0),
        jerk=0.0,
        length=0.0,
        risk=risk,
        converged=True,
        iterations=0,
        start=x,
        goal=x,
        notes=[*notes, "start = goal: nothing to plan"],
    )

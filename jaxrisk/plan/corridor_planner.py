"""The paper's planner: a smooth curve through the free space of the α-buffer union of balls.

RGB-D → the risk map's control values per point → the α buffer radius ρ_p of every point
(:func:`~jaxrisk.buffer_radii`, α = 0.1 in the paper) → balls → a seed path that clears
them (:mod:`~jaxrisk.plan.seeds`) → one safe polytope per segment
(:mod:`~jaxrisk.plan.corridor`, SplatNav's construction) → the minimum-jerk C² piecewise
Bézier curve with every control point in its polytope (:mod:`~jaxrisk.plan.smooth`, a QP
solved by qpax). By the convex-hull property the **continuous** curve is outside every
ball; the plan states its minimum clearance twice — sampled densely, and as the hull
bound, a certificate no sampling can miss.

:func:`plan_corridor` is the checked entry point: host code (the seed search, the QP)
around the pure, jittable stages — :func:`~jaxrisk.plan.corridor.corridor` (polytopes),
:func:`certify` (clearance of a curve), :mod:`~jaxrisk.plan.curves` (evaluation).
"""

from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from jaxrisk.core.buffer import buffer_radii
from jaxrisk.core.map_values import map_trajectory_values
from jaxrisk.core.riskmap import RiskMap
from jaxrisk.plan import curves, seeds
from jaxrisk.plan.corridor import (
    Balls,
    Corridor,
    balls_of,
    corridor,
    hull_bound,
    point_clearance,
    trim,
)
from jaxrisk.plan.costs import check_endpoint, held_object, map_bounds
from jaxrisk.plan.problem import PlanResult
from jaxrisk.plan.smooth import CurveConfig, curve_risk, solve

CERTIFY_SAMPLES = 64  # curve samples per piece for the sampled clearance


@jax.tree_util.register_static
@dataclass(frozen=True)
class CorridorPlanner:
    """Settings of the corridor planner (static).

    Attributes:
        pieces: S, Bézier pieces (= seed segments; a searched seed may need more).
        margin: m, metres of clearance asked for beyond the balls.
        max_planes: ball planes per polytope at most.
        curve: degree, solver tolerance and the optional risk term
            (``CurveConfig(risk_weight=…)``; 0, the default, is the paper's planner).
        speed: mean speed, m/s, that sets the time scale of the curve.
        grid: cells per side of the search grid, when the straight line is blocked.
        snap: move a start or goal that lies inside a ball to the nearest safe point
            (default: an error naming the ball).
        dt: seconds between the dense samples of ``CorridorPlan.samples``.
    """

    pieces: int = 16
    margin: float = 0.0
    max_planes: int = 48
    curve: CurveConfig = CurveConfig()
    speed: float = 0.2
    grid: int = 32
    snap: bool = False
    dt: float = 0.02

    def __post_init__(self):
        for name in ("pieces", "max_planes", "grid"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"CorridorPlanner.{name} must be an int ≥ 1, got {value!r}")
        for name, low in (("margin", 0.0), ("speed", None), ("dt", None)):
            value = getattr(self, name)
            ok = isinstance(value, int | float) and np.isfinite(value)
            if not ok or (value < 0 if low is not None else value <= 0):
                want = "≥ 0" if low is not None else "> 0"
                raise ValueError(f"CorridorPlanner.{name} must be a number {want}, got {value!r}")
        if not isinstance(self.curve, CurveConfig):
            raise TypeError(f"CorridorPlanner.curve must be a CurveConfig, got {self.curve!r}")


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
        corridor: the polytopes (:class:`~jaxrisk.plan.corridor.Corridor`).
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
    xp = jnp if isinstance(ctrl, jax.Array) else np
    s = xp.linspace(0.0, 1.0, CERTIFY_SAMPLES)
    basis = np.stack([curves.bernstein_row(ctrl.shape[-2] - 1, float(t)) for t in np.asarray(s)])
    dense = xp.einsum("mk,skd->smd", xp.asarray(basis), ctrl)  # [S, M, 3]
    return dict(
        bound=hull_bound(polytopes, ctrl, balls),
        sampled=xp.min(point_clearance(dense, balls), axis=-1),
    )


_polytopes = jax.jit(corridor, static_argnames=("max_planes", "margin"))
_buffers = jax.jit(buffer_radii, static_argnames=("alpha",))
_at_times = jax.jit(curves.at_times)


@jax.jit
def _risk(rmap: RiskMap, states: jax.Array) -> jax.Array:
    return map_trajectory_values(rmap, states[None, :, None]).trajectory_values[0, 0]


def _sampled(ctrl: np.ndarray, times: np.ndarray, t: np.ndarray) -> dict:
    """The curve at times ``t`` (padded to a power of two: few programs), host arrays."""
    size = 1 << max(int(len(t) - 1).bit_length(), 3)
    padded = np.concatenate([t, np.full(size - len(t), t[-1])])
    out = jax.device_get(_at_times(jnp.asarray(ctrl), jnp.asarray(times), jnp.asarray(padded)))
    out = {k: np.asarray(v, np.float64)[: len(t)] for k, v in out.items()}
    return dict(out, time=np.asarray(t, np.float64))  # the times asked for, exactly


def _inside(name: str, x: np.ndarray, balls: Balls, margin: float) -> tuple[float, int]:
    gap = seeds.clearance_at(x[None], balls)[0]
    if gap > margin:
        return gap, -1
    use = np.flatnonzero(np.asarray(balls.usable))
    centres = np.asarray(balls.centres)[use]
    radii = np.asarray(balls.radii)[use]
    j = int(np.argmin(np.linalg.norm(centres - x, axis=-1) - radii))
    return gap, int(use[j])


def _snap(x: np.ndarray, balls: Balls, margin: float, lo, hi) -> np.ndarray | None:
    """The nearest point (on 512 rays out to the map's size) with clearance > margin."""
    k = np.arange(512) + 0.5
    phi, z = np.pi * (1 + 5**0.5) * k, 1 - 2 * k / 512
    rays = np.stack([np.sqrt(1 - z**2) * np.cos(phi), np.sqrt(1 - z**2) * np.sin(phi), z], -1)
    reach = float(np.max(np.asarray(hi) - np.asarray(lo)))
    for r in np.linspace(reach / 256, reach, 256):
        cand = x + r * rays
        inside = np.all((cand >= lo) & (cand <= hi), axis=-1)
        gap = np.where(inside, seeds.clearance_at(cand, balls), -np.inf)
        if gap.max() > margin:
            return cand[int(np.argmax(gap > margin))]
    return None


def plan_corridor(
    rmap: RiskMap,
    start,
    goal,
    *,
    planner: CorridorPlanner = CorridorPlanner(),
    alpha: float = 0.1,
    held: int = 0,
) -> CorridorPlan:
    """Plan a smooth curve for held object ``held`` from ``start`` to ``goal`` outside every
    α-ball of ``rmap`` (the paper's risk-aware trajectory optimisation).

    Args:
        rmap: the scene's risk map.
        start, goal: ``[3]`` world positions, metres, inside the map's bounds.
        planner: :class:`CorridorPlanner` settings.
        alpha: the buffer level α (the paper: 0.1).
        held: which of the map's held objects is carried.

    Returns:
        A :class:`CorridorPlan`.

    Raises:
        ValueError: a start or goal outside the bounds or inside a ball (naming it; or
            ``snap``), a map whose every point is never safe at α, a corridor that cannot
            exist (no clear seed path: naming the blocking ball), or a polytope that needs
            more than ``max_planes`` planes.
    """
    if not isinstance(rmap, RiskMap):
        raise TypeError(f"rmap must be a jaxrisk.RiskMap, got {type(rmap).__name__}")
    if not isinstance(planner, CorridorPlanner):
        raise TypeError(f"planner must be a CorridorPlanner, got {type(planner).__name__}")
    if not (isinstance(alpha, int | float) and 0 < alpha < 1):
        raise ValueError(f"alpha must be in (0, 1), got {alpha!r}")
    bounds = map_bounds(rmap)
    start = check_endpoint("start", start, bounds).astype(np.float64)
    goal = check_endpoint("goal", goal, bounds).astype(np.float64)
    one = held_object(rmap, held)
    buffer = _buffers(one, alpha=float(alpha))
    balls = balls_of(one, buffer)
    radii = np.asarray(balls.radii)[np.asarray(balls.usable)]
    if len(radii) and not np.isfinite(radii).any():
        raise ValueError(
            f"every point of the map is never safe at α = {alpha:g} (its viability never "
            "reaches α): no position is outside the union of balls — plan with a lower α"
        )
    if not np.all(np.isfinite(radii)):
        j = int(np.flatnonzero(np.asarray(balls.usable))[np.argmax(~np.isfinite(radii))])
        raise ValueError(
            f"point {j} of the map ({np.round(np.asarray(rmap.points[j]), 3).tolist()}) is "
            f"never safe at α = {alpha:g}: its ball is the whole space — plan with a lower α"
        )
    margin = float(planner.margin)
    lo, hi = (np.asarray(b, np.float64) for b in bounds)
    notes = []
    ends = {}
    for name, x in (("start", start), ("goal", goal)):
        gap, ball = _inside(name, x, balls, margin)
        if ball >= 0:
            near = _snap(x, balls, margin, lo, hi) if planner.snap else None
            if near is None:
                pos = np.round(np.asarray(rmap.points[ball]), 3).tolist()
                raise ValueError(
                    f"{name} {np.round(x, 3).tolist()} is inside the α-ball of point {ball} "
                    f"({pos}, radius {float(balls.radii[ball]):.3f} m; clearance {gap:.3f} m)"
                    + ("" if planner.snap else ": move it, or ask for snap=True (--snap)")
                )
            notes.append(f"{name} moved {np.linalg.norm(near - x):.3f} m out of ball {ball}")
            x = near
        ends[name] = x
    start, goal = ends["start"], ends["goal"]
    if np.linalg.norm(goal - start) < 1e-6:
        return _stay(one, balls, start, alpha, margin, planner, notes)
    seed, kind = seeds.seed_path(start, goal, balls, lo, hi, planner.pieces, margin, planner.grid)
    found = _polytopes(
        jnp.asarray(seed, jnp.float32), balls, jnp.asarray(lo, jnp.float32),
        jnp.asarray(hi, jnp.float32), planner.max_planes, margin,
    )  # fmt: skip
    left = np.asarray(found.left)
    if left.any():
        i = int(np.argmax(left))
        raise ValueError(
            f"the polytope of segment {i} needs more than max_planes = {planner.max_planes} "
            f"planes ({int(left[i])} balls not yet excluded): raise max_planes"
        )
    used = -(-max(int(np.max(found.planes)), 1) // 4) * 4  # slots in steps of 4: few programs
    polytopes = jax.device_get(trim(found, min(used, planner.max_planes)))
    cfg = planner.curve
    risk = curve_risk(one, cfg.samples) if cfg.risk_weight > 0 else None
    out = solve(polytopes, seed, cfg, risk)
    host = Balls(*(np.asarray(x, np.float64) for x in (balls.centres, balls.radii)),
                 np.asarray(balls.usable))  # fmt: skip
    exact = Corridor(
        np.asarray(polytopes.normals, np.float64), np.asarray(polytopes.offsets, np.float64),
        *(np.asarray(x) for x in (polytopes.ball, polytopes.planes, polytopes.left,
                                  polytopes.gap, polytopes.nearest)), polytopes.margin,
    )  # fmt: skip
    out.update(certify(exact, out["ctrl"], host), corridor=polytopes)
    return _finish(one, balls, out, seed, kind, start, goal, alpha, margin, planner, notes)


def _finish(rmap, balls, out, seed, kind, start, goal, alpha, margin, planner, notes):
    length = float(np.sum(np.linalg.norm(np.diff(seed, axis=0), axis=-1)))
    pieces = seed.shape[0] - 1
    scale = max(length, 1e-9) / (pieces * planner.speed)  # seconds per unit of solve time
    times = np.asarray(out["times"], np.float64) * scale
    ctrl = np.asarray(out["ctrl"], np.float64)
    total = float(times.sum())
    t = np.append(np.arange(0.0, total, planner.dt), total)
    dense = _sampled(ctrl, times, t)
    states = _sampled(ctrl, times, np.linspace(0.0, total, pieces + 1))["position"][1:]
    risk = float(_risk(rmap, jnp.asarray(states, jnp.float32)))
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
        result=result, ctrl=ctrl, durations=times, seed=seed, seed_kind=kind,
        corridor=jax.device_get(out["corridor"]),
        samples=dense,
        alpha=float(alpha), margin=margin,
        clearance_sampled=float(np.min(out["sampled"])), clearance_bound=bound,
        certified=bool(bound >= 0), jerk=jerk, length=curve_length, risk=risk,
        converged=bool(out["converged"]), iterations=int(out["iterations"]),
        start=start, goal=goal, notes=notes,
    )  # fmt: skip


def _stay(rmap, balls, x, alpha, margin, planner, notes):
    """start = goal: the curve that stays (no motion, clearance of the point itself)."""
    gap = float(seeds.clearance_at(x[None], balls)[0])
    n = planner.curve.degree
    empty = Corridor(
        np.zeros((1, 6, 3)), np.zeros((1, 6)), np.full((1, 6), -1), np.zeros(1), np.zeros(1),
        np.full(1, gap), np.full(1, -1), margin,
    )  # fmt: skip
    states = jnp.asarray(x[None], jnp.float32)
    risk = float(_risk(rmap, states))
    zeros = np.zeros((1, 3))
    result = PlanResult(
        states, states, jnp.zeros((), jnp.float32), jnp.zeros(1), states[None], jnp.zeros(1)
    )
    return CorridorPlan(
        result=result, ctrl=np.broadcast_to(x, (1, n + 1, 3)).copy(), durations=np.zeros(1),
        seed=np.stack([x, x]), seed_kind="stay", corridor=empty,
        samples=dict(time=np.zeros(1), position=x[None], velocity=zeros, acceleration=zeros),
        alpha=float(alpha), margin=margin, clearance_sampled=gap, clearance_bound=gap,
        certified=bool(gap >= 0), jerk=0.0, length=0.0, risk=risk, converged=True,
        iterations=0, start=x, goal=x, notes=[*notes, "start = goal: nothing to plan"],
    )  # fmt: skip

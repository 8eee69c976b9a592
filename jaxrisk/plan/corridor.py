"""The paper's planner: a smooth curve through the free space of the α-buffer union of balls.

RGB-D → the risk map's control values per point → the α buffer radius ρ_p of every point
(:func:`~jaxrisk.buffer_radii`, α = 0.1 in the paper) → balls → a seed path that clears
them (:mod:`~jaxrisk.plan.seeds`) → one safe polytope per segment
(:mod:`~jaxrisk.plan.polytopes`, SplatNav's construction) → the minimum-jerk C² piecewise
Bézier curve with every control point in its polytope (:mod:`~jaxrisk.plan.smooth`, a QP
solved by qpax). By the convex-hull property the **continuous** curve is outside every
ball; the plan states its minimum clearance twice — sampled densely, and as the hull
bound, a certificate no sampling can miss.

:func:`plan_corridor` is the checked entry point: host code (the seed search, the QP)
around the pure, jittable stages — :func:`~jaxrisk.plan.polytopes.corridor` (polytopes),
:func:`~jaxrisk.plan.corridor_result.certify` (clearance of a curve),
:mod:`~jaxrisk.plan.curves` (evaluation).
"""

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

import jaxrisk.plan.seeds as seeds
from jaxrisk.core.budget import check_budget
from jaxrisk.maps.buffer import buffer_radii
from jaxrisk.maps.riskmap import RiskMap
from jaxrisk.plan.corridor_result import CorridorPlan, certify, curve_plan, stay_plan
from jaxrisk.plan.costs import check_endpoint, held_object, map_bounds
from jaxrisk.plan.polytopes import Balls, balls_of, corridor, host_float64, trim
from jaxrisk.plan.smooth import CurveConfig, curve_risk, solve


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
        grid: the search grid has about grid³ cubic cells, spread over the workspace
            box (a thin slab: fine cells in its plane), when the straight line is blocked.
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
        for name, want, ok in (
            ("margin", "≥ 0", lambda v: 0 <= v < np.inf),
            ("speed", "> 0", lambda v: 0 < v < np.inf),
            ("dt", "> 0", lambda v: 0 < v < np.inf),
        ):
            value = getattr(self, name)
            if not isinstance(value, int | float) or isinstance(value, bool) or not ok(value):
                raise ValueError(f"CorridorPlanner.{name} must be a number {want}, got {value!r}")
        if not isinstance(self.curve, CurveConfig):
            raise TypeError(f"CorridorPlanner.curve must be a CurveConfig, got {self.curve!r}")


# bytes held per unit of each count (estimates of the arrays held at once, with copies)
SAMPLE_BYTES = 512  # a dense curve sample: time, position, velocity, acceleration (host
# float64 and device float32, padded to a power of two), clearance, and its plan.csv row
QP_ENTRY_BYTES = 32  # an entry of the QP's dense (3·S·(n+1))² matrices (energy, scaled)
GRID_CELL_BYTES = 64  # a cell of the seed search grid: centre, clearance, cost, parent


def check_corridor_budget(planner: CorridorPlanner, pieces: int, length: float) -> None:
    """Refuse a plan whose curve samples (``length / speed / dt``), QP (``pieces``) or
    search grid (``grid³``) would exceed the memory budget (:mod:`jaxrisk.core.budget`)."""
    seconds = length / planner.speed
    samples = seconds / planner.dt + 2
    check_budget(
        f"dt = {planner.dt:g} s at speed {planner.speed:g} m/s over {length:.3g} m: "
        f"{samples:,.0f} curve samples",
        samples * SAMPLE_BYTES,
        "a larger dt or speed",
    )
    size = 3 * pieces * (planner.curve.degree + 1)
    qp = f"{pieces:,} Bézier pieces: a QP of {size:,} variables"
    check_budget(qp, size**2 * QP_ENTRY_BYTES, "fewer pieces")
    grid = f"a seed search grid of {planner.grid:,}³ cells"
    check_budget(grid, planner.grid**3 * GRID_CELL_BYTES, "a smaller grid")


_polytopes = jax.jit(corridor, static_argnames=("max_planes", "margin"))
_buffers = jax.jit(buffer_radii, static_argnames=("alpha",))


def _workspace(bounds, box) -> tuple[np.ndarray, np.ndarray]:
    """The map's bounds, intersected with a user's ``(lo, hi)`` box when given."""
    if box is None:
        return bounds
    try:
        lo, hi = (np.asarray(b, np.float64) for b in box)
    except (TypeError, ValueError) as err:
        raise ValueError(f"bounds must be (lo [3], hi [3]) in metres, got {box!r}") from err
    if lo.shape != (3,) or hi.shape != (3,) or np.isnan([lo, hi]).any():
        raise ValueError(f"bounds must be two [3] corners (±inf: no limit), got {box!r}")
    lo, hi = np.maximum(lo, bounds[0]), np.minimum(hi, bounds[1])
    if np.any(lo > hi):
        raise ValueError(
            f"bounds {np.round(box, 3).tolist()} do not overlap the map's bounds "
            f"{np.round(bounds, 3).tolist()}"
        )
    return lo.astype(np.float32), hi.astype(np.float32)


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
    bounds=None,
    balls: Balls | None = None,
) -> CorridorPlan:
    """Plan a smooth curve for held object ``held`` from ``start`` to ``goal`` outside every
    α-ball of ``rmap`` (the paper's risk-aware trajectory optimisation).

    Args:
        rmap: the scene's risk map.
        start, goal: ``[3]`` world positions, metres, inside the map's bounds.
        planner: :class:`CorridorPlanner` settings.
        alpha: the buffer level α (the paper: 0.1).
        held: which of the map's held objects is carried.
        bounds: optional workspace box ``(lo [3], hi [3])``, intersected with the map's
            bounds (its points ± the likelihood range), e.g. a slab around a carry height.
        balls: optional obstacles to use instead of the map's α-balls (e.g. one uniform
            radius around every point: a geometric baseline); the map still scores the
            curve.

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
    if rmap.corrupt is not None and bool(rmap.corrupt):
        raise ValueError(
            "the risk map was built from corrupt (non-finite) features: every position is "
            "unsafe on it, so there is no plan — rebuild it from sound features"
        )
    bounds = _workspace(map_bounds(rmap), bounds)
    start = check_endpoint("start", start, bounds).astype(np.float64)
    goal = check_endpoint("goal", goal, bounds).astype(np.float64)
    check_corridor_budget(planner, planner.pieces, float(np.linalg.norm(goal - start)))
    one = held_object(rmap, held)
    if balls is None:
        balls = balls_of(one, _buffers(one, alpha=float(alpha)))
    elif not isinstance(balls, Balls) or np.shape(balls.centres) != np.shape(one.points):
        raise ValueError(
            f"balls must be a jaxrisk Balls with one ball per map point ({np.shape(one.points)}"
            f" centres), got {type(balls).__name__}"
            + (f" with {np.shape(balls.centres)}" if isinstance(balls, Balls) else "")
        )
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
                where = "inside" if gap <= 0 else f"within the margin {margin:g} m of"
                raise ValueError(
                    f"{name} {np.round(x, 3).tolist()} is {where} the α-ball of point {ball} "
                    f"({pos}, radius {float(balls.radii[ball]):.3f} m; clearance {gap:.3f} m)"
                    + (
                        ": no safe point near it"
                        if planner.snap
                        else ": move it, or ask for snap=True (--snap)"
                    )
                )
            notes.append(f"{name} moved {np.linalg.norm(near - x):.3f} m out of ball {ball}")
            x = near
        ends[name] = x
    start, goal = ends["start"], ends["goal"]
    if np.linalg.norm(goal - start) < 1e-6:
        return stay_plan(one, balls, start, alpha, margin, planner, notes)
    seed, kind = seeds.seed_path(start, goal, balls, lo, hi, planner.pieces, margin, planner.grid)
    length = float(np.sum(np.linalg.norm(np.diff(seed, axis=0), axis=-1)))
    check_corridor_budget(planner, len(seed) - 1, length)  # a searched seed: longer, more pieces
    if len(seed) - 1 > planner.pieces:
        notes.append(
            f"the searched seed path has {len(seed) - 1} segments, more than pieces = "
            f"{planner.pieces}: one piece per segment, {len(seed) - 1} pieces"
        )
    found = _polytopes(
        jnp.asarray(seed, jnp.float32),
        balls,
        jnp.asarray(lo, jnp.float32),
        jnp.asarray(hi, jnp.float32),
        planner.max_planes,
        margin,
    )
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
    exact = certify(host_float64(polytopes), out["ctrl"], host_float64(balls))
    out.update(exact, corridor=polytopes)
    return curve_plan(one, balls, out, seed, kind, start, goal, alpha, margin, planner, notes)

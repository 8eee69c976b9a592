"""The corridor QP: a C² piecewise Bézier curve of minimum jerk inside safe polytopes.

Given a seed path of S segments and its :class:`~jaxrisk.plan.polytopes.Corridor`, find
control points ``P [S, n + 1, 3]`` minimising Σ_i ∫ ‖x'''‖² dt subject to: the start and
goal fixed, rest at both ends (zero velocity and acceleration), value, velocity and
acceleration continuous at every join, and every control point of piece i inside polytope
i — so the continuous curve is inside the corridor (convex hull), outside every ball.
Piece durations are proportional to segment length, with mean 1 while solving (the
geometric optimum does not depend on the time scale); the caller scales them to a speed.

The QP is sparse (three non-zeros per polytope row) and solved in float64 by Clarabel, an
interior-point solver, in units of the rest-to-rest minimum jerk between start and goal
(:func:`jerk_bound`: the optimum is ≥ 1), then polished on its active set (the planes it
touches held as equalities, the KKT system solved exactly): the minimum-jerk curve over
many pieces lies so near the energy's null space that the interior-point iterates can
stop far from it (a straight corridor of 32 pieces: 7–9× the minimum jerk), the polished
one is the optimum. On the demo's map a 16-piece problem (288 variables, ~150
equalities, ~1,200 inequalities) takes ~20 ms; the solution satisfies its polytopes to
~1e-7 m, so the convex-hull certificate holds at the margin asked for. (qpax, the JAX
interior-point solver, was tried first: dense float32 factorisations made the same
problem take seconds without converging to 1e-5.)

Risk in the loop (``risk_weight > 0``): a few sequential convex steps add the linearised
map risk of the sampled curve, w·∇R(P_k)·P, inside a trust region ‖P − P_k‖∞ ≤ δ; every
iterate is feasible, and the one with the lowest jerk / jerk₀ + w·R is returned (jerk₀:
the paper's curve's).
"""

import warnings
from dataclasses import dataclass

import jax
import numpy as np
import scipy.sparse as sp

import jaxrisk.plan.curves as curves
from jaxrisk.plan.polytopes import Corridor


@jax.tree_util.register_static
@dataclass(frozen=True)
class CurveConfig:
    """The curve and its solver (static).

    Attributes:
        degree: n of each Bézier piece (≥ 5: C² joins leave room to move).
        tolerance: the QP's relative accuracy (Clarabel's gap and feasibility tolerances).
        iterations: interior-point iterations at most.
        risk_weight: w of the map risk beyond the hard constraint (0: the paper's planner):
            the curve minimises jerk / (the paper's curve's jerk) + w · risk, so w = 1
            trades a doubling of the jerk for one unit of risk.
        risk_steps: sequential convex steps with the risk term.
        trust: δ, metres a control point may move in one risk step.
        samples: curve samples per piece for the risk term.
    """

    degree: int = 5
    tolerance: float = 1e-8
    iterations: int = 100
    risk_weight: float = 0.0
    risk_steps: int = 4
    trust: float = 0.05
    samples: int = 8

    def __post_init__(self):
        if not isinstance(self.degree, int) or self.degree < 5:
            raise ValueError(f"CurveConfig.degree must be an int ≥ 5, got {self.degree!r}")
        for name in ("iterations", "risk_steps", "samples"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"CurveConfig.{name} must be an int ≥ 1, got {value!r}")
        for name in ("tolerance", "trust"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and 0 < value < np.inf):
                raise ValueError(f"CurveConfig.{name} must be a number > 0, got {value!r}")
        w = self.risk_weight
        if not (isinstance(w, int | float) and 0 <= w < np.inf):
            raise ValueError(f"CurveConfig.risk_weight must be a number ≥ 0, got {w!r}")


def jerk_bound(path: np.ndarray, times: np.ndarray) -> float:
    """720 D² / T⁵: the jerk of the minimum-jerk rest-to-rest straight line from the path's
    start to its goal (D apart) in the total time T — a lower bound on every rest-to-rest
    curve's jerk between them, so the QP in its units has an optimum ≥ 1. The interior
    point solver's tolerances are absolute as well as relative: in units whose optimum is
    ~1e-7 (e.g. the energy's mean diagonal) it stops far from the optimum."""
    path = np.asarray(path, np.float64)
    d = max(float(np.linalg.norm(path[-1] - path[0])), 1e-3)
    return 720.0 * d**2 / float(np.sum(times)) ** 5


def durations(path: np.ndarray) -> np.ndarray:
    """Piece durations ``[S]`` ∝ segment length, mean 1 (a zero-length segment gets a
    small share, so no division by zero)."""
    length = np.linalg.norm(np.diff(np.asarray(path, np.float64), axis=0), axis=-1)
    length = np.maximum(length, 1e-3 * max(float(np.mean(length)), 1e-9))
    return length / np.mean(length)


def problem(polytopes: Corridor, path: np.ndarray, degree: int) -> dict:
    """The QP's float64 data: ``energy`` (jerk, one quadratic form in all coordinates,
    variables piece-major then control point then x, y, z), equalities ``a z = b``,
    inequalities ``g z ≤ h`` (real planes only), ``times``, ``centre`` (coordinates are
    relative to the midpoint of start and goal, for conditioning)."""
    path = np.asarray(path, np.float64)
    n, s = degree, path.shape[0] - 1
    times = durations(path)
    centre = 0.5 * (path[0] + path[-1])
    energy = np.kron(curves.jerk_matrix(n, times), np.eye(3))
    a = np.kron(np.vstack([curves.continuity(n, times), curves.endpoints(n, s)]), np.eye(3))
    b = np.concatenate([np.zeros(a.shape[0] - 6), path[0] - centre, path[-1] - centre])
    normals = np.asarray(polytopes.normals, np.float64)  # [S, K, 3]
    offsets = np.asarray(polytopes.offsets, np.float64) - normals @ centre
    real = np.any(normals != 0, axis=-1)  # unused slots: 0 · x ≤ 1
    piece, plane = np.nonzero(real)  # one row per (real plane, control point of its piece)
    point = np.arange(n + 1)
    first = (piece[:, None] * (n + 1) + point[None]) * 3  # [R, n + 1]: x of each point
    rows = np.repeat(np.arange(first.size), 3)
    cols = (first.reshape(-1, 1) + np.arange(3)).reshape(-1)
    vals = np.repeat(normals[piece, plane], n + 1, axis=0).reshape(-1)
    g = sp.csc_matrix((vals, (rows, cols)), shape=(first.size, s * (n + 1) * 3))
    h = np.repeat(offsets[piece, plane], n + 1)
    return dict(energy=energy, a=a, b=b, g=g, h=h, times=times, centre=centre)


def _clarabel(q, linear, a, b, g, h, config: CurveConfig):
    """min ½ xᵀqx + linearᵀx s.t. a x = b, g x ≤ h, by Clarabel, then polished
    (:func:`_polish`): ``(x, ok, iterations, status)``, ok when x is feasible."""
    import clarabel

    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.max_iter = config.iterations
    for name in ("tol_gap_abs", "tol_gap_rel", "tol_feas", "tol_ktratio"):
        setattr(settings, name, config.tolerance)
    constraints = sp.vstack([sp.csc_matrix(a), g]).tocsc()
    cones = [clarabel.ZeroConeT(a.shape[0]), clarabel.NonnegativeConeT(g.shape[0])]
    upper = sp.triu(sp.csc_matrix(q)).tocsc()
    solver = clarabel.DefaultSolver(
        upper,
        np.asarray(linear, np.float64),
        constraints,
        np.concatenate([b, h]),
        cones,
        settings,
    )
    sol = solver.solve()
    status = str(sol.status)
    x = np.array(sol.x)
    if status not in ("Solved", "AlmostSolved", "InsufficientProgress", "MaxIterations"):
        return x, False, int(sol.iterations), status  # infeasible, or numerically lost
    polished = _polish(q, linear, a, b, g, h, x)
    if polished is not None:
        x = polished
    return x, _feasible(a, b, g, h, x), int(sol.iterations), status


def _feasible(a, b, g, h, x, tol: float = 1e-7) -> bool:
    """a x = b and g x ≤ h to ``tol`` (metres: the QP's rows are positions and planes)."""
    if not np.all(np.isfinite(x)):
        return False
    eq = np.max(np.abs(a @ x - b), initial=0.0)
    return bool(eq <= tol and np.max(g @ x - h, initial=-np.inf) <= tol)


def _polish(q, linear, a, b, g, h, x, active_tol: float = 1e-6):
    """The exact optimum on the interior-point solution's active set (as OSQP polishes):
    the planes within ``active_tol`` of x held as equalities, the KKT system solved
    exactly (LDLᵀ; least squares when redundant rows make it singular). The
    interior-point method stops where its tolerances say, and the minimum-jerk problem
    over many pieces sits so near the energy's null space (a straight corridor's optimum
    is one quintic) that there it can stop far from the optimum; the polished point is
    returned when it is feasible and no worse, else None."""
    import scipy.linalg

    g = sp.csr_matrix(g)
    rows = np.flatnonzero(h - g @ x <= active_tol)
    c = np.vstack([np.asarray(a, np.float64), g[rows].toarray()])
    n, m = q.shape[0], c.shape[0]
    kkt = np.block([[np.asarray(q, np.float64), c.T], [c, np.zeros((m, m))]])
    rhs = np.concatenate([-np.asarray(linear, np.float64), b, h[rows]])
    try:  # LU keeps the tiny curvature the optimum lives in; least squares if singular
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", scipy.linalg.LinAlgWarning)
            sol = scipy.linalg.solve(kkt, rhs, assume_a="sym")
    except (ValueError, np.linalg.LinAlgError):
        try:
            sol = scipy.linalg.lstsq(kkt, rhs)[0]
        except (ValueError, np.linalg.LinAlgError):
            return None
    new = sol[:n]
    if not _feasible(a, b, g, h, new):
        return None

    def cost(z):
        return 0.5 * z @ q @ z + linear @ z

    return new if cost(new) <= cost(x) + 1e-12 * max(1.0, abs(cost(x))) else None


def solve(
    polytopes: Corridor,
    path: np.ndarray,
    config: CurveConfig = CurveConfig(),
    risk=None,
) -> dict:
    """Control points of the minimum-jerk curve through ``polytopes`` along ``path``.

    Args:
        polytopes: the safe polytopes of ``path``'s S segments.
        path: ``[S + 1, 3]`` the seed path (start first, goal last).
        config: degree and solver.
        risk: ``risk(ctrl [S, n + 1, 3], times [S]) -> (value, gradient)``, the map risk
            of a curve and its gradient in the control points, for ``config.risk_weight``.

    Returns:
        ``ctrl [S, n + 1, 3]``, ``times [S]`` (mean 1), ``jerk`` (energy at those times),
        ``converged``, ``iterations`` (of the first solve), ``status``, ``history``
        (jerk / jerk₀ + w·risk of every iterate; the best is returned).

    Raises:
        ValueError: the solver finds no curve (naming its status).
    """
    n = config.degree
    data = problem(polytopes, path, n)
    energy = data["energy"]
    q = energy / jerk_bound(path, data["times"])  # the optimum is ≥ 1 in these units
    s = np.asarray(path).shape[0] - 1
    size = q.shape[0]
    args = (data["a"], data["b"], data["g"], data["h"])
    x, ok, iterations, status = _clarabel(2.0 * q, np.zeros(size), *args, config)
    if not ok:
        raise ValueError(f"the corridor QP found no curve (Clarabel: {status})")
    converged = ok

    def unpack(x):
        return x.reshape(s, n + 1, 3) + data["centre"]

    first = max(float(x @ q @ x), 1e-12)  # the paper's curve's jerk: the unit of the trade
    use_risk = risk is not None and config.risk_weight > 0
    history, best, best_value = [], x, None
    current = x
    box = sp.vstack([data["g"], sp.eye(size), -sp.eye(size)]).tocsc()  # polytopes + trust
    for step in range(config.risk_steps + 1 if use_risk else 1):
        value = current @ q @ current / first
        if use_risk:
            r, grad = risk(unpack(current), data["times"])
            value += config.risk_weight * r
        history.append(value)
        if best_value is None or value < best_value:
            best, best_value = current, value
        if not use_risk or step == config.risk_steps:
            break
        grad = np.where(np.isfinite(grad), grad, 0.0).reshape(-1)
        h = np.concatenate([data["h"], current + config.trust, config.trust - current])
        # min zᵀqz/first + w·gradᵀz  ⇔  min ½zᵀ(2q)z + first·w·gradᵀz
        new, ok, _, _ = _clarabel(
            2.0 * q, first * config.risk_weight * grad, data["a"], data["b"], box, h, config
        )
        if not ok or not np.all(np.isfinite(new)):
            break
        current = new
    return dict(
        ctrl=unpack(best),
        times=data["times"],
        jerk=float(best @ energy @ best),
        converged=bool(converged),
        iterations=iterations,
        status=status,
        history=np.array(history),
    )


def curve_risk(rmap, per_piece: int):
    """``risk(ctrl, times) -> (value, gradient)``: the map's trajectory value of the curve
    sampled ``per_piece`` times per piece (one held object), jitted with its gradient."""
    import jax.numpy as jnp

    from jaxrisk.maps.query import map_trajectory_values

    def value(ctrl, times):
        x = curves.sample(ctrl, times, per_piece)["position"]
        return map_trajectory_values(rmap, x[None, :, None, :]).trajectory_values[0, 0]

    both = jax.jit(jax.value_and_grad(value))

    def risk(ctrl, times):
        v, g = both(jnp.asarray(ctrl, jnp.float32), jnp.asarray(times, jnp.float32))
        return float(v), np.asarray(g, np.float64)

    return risk

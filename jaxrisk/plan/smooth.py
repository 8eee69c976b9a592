"""The corridor QP: a C² piecewise Bézier curve of minimum jerk inside safe polytopes.

Given a seed path of S segments and its :class:`~jaxrisk.plan.corridor.Corridor`, find
control points ``P [S, n + 1, 3]`` minimising Σ_i ∫ ‖x'''‖² dt subject to: the start and
goal fixed, rest at both ends (zero velocity and acceleration), value, velocity and
acceleration continuous at every join, and every control point of piece i inside polytope
i — so the continuous curve is inside the corridor (convex hull), outside every ball.
Piece durations are proportional to segment length, with mean 1 while solving (the
geometric optimum does not depend on the time scale); the caller scales them to a speed.

The QP is sparse (three non-zeros per polytope row) and solved in float64 by Clarabel, an
interior-point solver: on the demo's map a 16-piece problem (288 variables, ~150
equalities, ~1,200 inequalities) takes ~20 ms to a relative accuracy of 1e-8, and the
solution satisfies its polytopes to ~1e-7 m, so the convex-hull certificate holds at the
margin asked for. (qpax, the JAX interior-point solver, was tried first: dense float32
factorisations made the same problem take seconds without converging to 1e-5.)

Risk in the loop (``risk_weight > 0``): a few sequential convex steps add the linearised
map risk of the sampled curve, w·∇R(P_k)·P, inside a trust region ‖P − P_k‖∞ ≤ δ; every
iterate is feasible, and the one with the lowest jerk / jerk₀ + w·R is returned (jerk₀:
the paper's curve's).
"""

from dataclasses import dataclass

import jax
import numpy as np
import scipy.sparse as sp

import jaxrisk.plan.curves as curves
from jaxrisk.plan.corridor import Corridor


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
    ok = str(sol.status) in ("Solved", "AlmostSolved")
    return np.array(sol.x), ok, int(sol.iterations), str(sol.status)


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
    scale = np.trace(energy) / energy.shape[0]  # the QP in units of its mean diagonal
    q = energy / scale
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

"""Distances → histogram → smoothed CDF → exact constrained Bézier fit.

The fit solves

    min_c ‖B c − y‖²   s.t.   0 ≤ c₀ ≤ c₁ ≤ … ≤ c_{n−1} ≤ 1

with B the ``[bins, n]`` Bernstein matrix at the bin edges, by a primal active-set method
(Nocedal & Wright, Algorithm 16.3): finitely many steps, each an equality-constrained
least-squares solve, ending at a point that satisfies the KKT conditions exactly (up to
linear-algebra rounding). ``kkt_residuals`` reports them.
"""

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d


def distance_cdf(
    distances: np.ndarray, max_distance: float, bins: int = 100, sigma: float = 1.0
) -> np.ndarray | None:
    """Empirical CDF P(d̂ < edge) at the bin edges, from one trajectory's distances.

    NaN distances (frames where an object was not seen) are ignored. Distances beyond D
    count in the total, so the CDF ends at the fraction of distances within D (the
    original dropped them and forced 1). The in-range histogram is smoothed with a
    Gaussian of ``sigma`` bins (``mode="nearest"``) and rescaled to keep its mass.

    Returns:
        ``[bins]`` non-decreasing values in [0, 1], or None when no distance is finite.
    """
    d = np.asarray(distances, np.float64)
    d = d[np.isfinite(d)]
    if d.size == 0:
        return None
    inside = d[d <= max_distance]
    hist = np.histogram(np.clip(inside, 0.0, max_distance), bins=bins, range=(0.0, max_distance))[0]
    hist = hist.astype(np.float64)
    if hist.sum() > 0 and sigma > 0:
        smooth = gaussian_filter1d(hist, sigma, mode="nearest")
        hist = smooth * (hist.sum() / smooth.sum())
    return np.cumsum(hist) / d.size


TARGETS = ("frames", "closest")


def closest_cdf(
    distances: np.ndarray, max_distance: float, bins: int = 100, sigma: float = 1.0
) -> np.ndarray | None:
    """The CDF of one trajectory's **closest approach**: a step at its smallest finite
    distance, smoothed like :func:`distance_cdf` (0 everywhere when it stays beyond D).

    Averaged over a pair's trajectories (what a least-squares fit of many such targets
    learns), it is the distribution of how close the demonstrator comes — P(d̂_min < d)
    — instead of the share of frames within d: a demonstrator who keeps 30 cm from a
    laptop gives g(d) ≈ 0 below 30 cm, however long it spends far away.

    Returns:
        ``[bins]`` non-decreasing values in [0, 1], or None when no distance is finite.
    """
    finite = np.asarray(distances, np.float64)[np.isfinite(distances)]
    if not finite.size:
        return None
    return distance_cdf(finite.min(keepdims=True), max_distance, bins, sigma)


def trajectory_cdf(distances, max_distance: float, target: str = "frames", **kw):
    """One trajectory's target CDF: ``frames`` (every frame's distance, the paper's) or
    ``closest`` (its closest approach, :func:`closest_cdf`)."""
    if target == "frames":
        return distance_cdf(distances, max_distance, **kw)
    if target == "closest":
        return closest_cdf(distances, max_distance, **kw)
    raise ValueError(f"target must be one of {TARGETS}, got {target!r}")


def bernstein_matrix(bins: int, n: int) -> np.ndarray:
    """``[bins, n]`` float64 Bernstein basis at the bin edges t = (i + 1) / bins."""
    from jaxrisk.core.bezier import bernstein_basis

    return bernstein_basis((np.arange(bins) + 1.0) / bins, n)


def _constraints(n: int) -> tuple[np.ndarray, np.ndarray]:
    """G c ≤ h for 0 ≤ c₀, cᵢ ≤ cᵢ₊₁, c_{n−1} ≤ 1."""
    g = np.zeros((n + 1, n))
    g[0, 0] = -1.0
    for i in range(n - 1):
        g[i + 1, i], g[i + 1, i + 1] = 1.0, -1.0
    g[n, n - 1] = 1.0
    h = np.zeros(n + 1)
    h[n] = 1.0
    return g, h


@dataclass
class BezierFit:
    ctrl: np.ndarray  # [n]
    objective: float  # ‖B c − y‖²
    active: tuple[int, ...]  # indices of active constraints
    multipliers: np.ndarray  # [n + 1] Lagrange multipliers (0 for inactive)
    iterations: int


def fit_bezier(cdf: np.ndarray, n: int = 10) -> BezierFit:
    """Exact monotone, [0, 1]-bounded least-squares Bézier fit of ``cdf`` at the bin edges."""
    y = np.asarray(cdf, np.float64)
    b = bernstein_matrix(y.size, n)
    q, c = b.T @ b, -(b.T @ y)
    g, h = _constraints(n)
    x = (np.arange(n) + 1.0) / (n + 2.0)  # strictly feasible start
    work: list[int] = []
    lam = np.zeros(n + 1)
    iterations = 0
    while iterations < 10 * (n + 1):
        iterations += 1
        # equality-constrained step: min ½pᵀQp + (Qx + c)ᵀp  s.t. G_W p = 0
        grad = q @ x + c
        a = g[work]
        kkt = np.block([[q, a.T], [a, np.zeros((len(work), len(work)))]])
        sol = np.linalg.lstsq(kkt, -np.concatenate([grad, np.zeros(len(work))]), rcond=None)[0]
        p, mu = sol[:n], sol[n:]
        if np.linalg.norm(p) < 1e-12:
            lam = np.zeros(n + 1)
            lam[work] = mu
            if not work or mu.min() >= -1e-12:
                break
            work.pop(int(np.argmin(mu)))
            continue
        # step length to the nearest blocking inactive constraint
        alpha, block = 1.0, None
        for i in range(n + 1):
            if i in work:
                continue
            gp = g[i] @ p
            if gp > 1e-15:
                step = (h[i] - g[i] @ x) / gp
                if step < alpha:
                    alpha, block = step, i
        x = x + alpha * p
        if block is not None:
            work.append(block)
    residual = b @ x - y
    return BezierFit(x, float(residual @ residual), tuple(sorted(work)), lam, iterations)


def kkt_residuals(fit: BezierFit, cdf: np.ndarray) -> dict[str, float]:
    """Largest violation of stationarity, primal feasibility, dual feasibility, complementarity."""
    y = np.asarray(cdf, np.float64)
    n = fit.ctrl.size
    b = bernstein_matrix(y.size, n)
    g, h = _constraints(n)
    grad = b.T @ (b @ fit.ctrl - y)  # ½‖Bc − y‖² gradient
    slack = g @ fit.ctrl - h
    return dict(
        stationarity=float(np.abs(grad + g.T @ fit.multipliers).max()),
        primal=float(max(slack.max(), 0.0)),
        dual=float(max(-fit.multipliers.min(), 0.0)),
        complementarity=float(np.abs(fit.multipliers * slack).max()),
    )

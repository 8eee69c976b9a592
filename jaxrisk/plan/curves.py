"""Piecewise Bézier curves in time: evaluation, derivatives, the jerk energy and the
continuity constraints of a C² spline (NumPy float64 for the constant matrices).

Piece i (of S) has control points P_i0 … P_in (degree n) and duration T_i; on it
x(t) = Σ_k P_ik B_k^n(s), s = (t − t_i)/T_i, and the r-th time derivative is
x⁽ʳ⁾ = n!/(n − r)! · T_i⁻ʳ · Σ_k Δʳ P_ik B_k^{n−r}(s). The jerk energy of a piece is
∫ ‖x'''‖² dt = T_i⁻⁵ · (n!/(n − 3)!)² · Σ_ab M_ab Δ³P_a · Δ³P_b with M the Gram matrix of
the degree-(n − 3) Bernstein basis, M_ab = C(m,a)C(m,b) / (C(2m, a + b)(2m + 1)).
By the convex-hull property a piece lies inside any convex set holding its control points.
"""

from math import comb, factorial

import jax
import jax.numpy as jnp
import numpy as np

from jaxrisk.core.bezier import bernstein_basis


def difference(n: int, r: int) -> np.ndarray:
    """``[n + 1 − r, n + 1]``: the r-th forward difference of n + 1 control points."""
    d = np.eye(n + 1)
    for _ in range(r):
        d = d[1:] - d[:-1]
    return d


def bernstein_gram(m: int) -> np.ndarray:
    """∫₀¹ B_a^m B_b^m ds for a, b = 0 … m."""
    a = np.arange(m + 1)
    num = np.array([[comb(m, i) * comb(m, j) for j in a] for i in a], np.float64)
    den = np.array([[comb(2 * m, i + j) * (2 * m + 1) for j in a] for i in a], np.float64)
    return num / den


def jerk_matrix(n: int, durations: np.ndarray) -> np.ndarray:
    """``[S(n+1), S(n+1)]``: the jerk energy Σ_i ∫ ‖x'''‖² dt of one coordinate as a quadratic
    form in the control points (piece-major)."""
    if n < 3:
        raise ValueError(f"a jerk cost needs degree ≥ 3, got {n}")
    d3 = difference(n, 3)
    one = (factorial(n) / factorial(n - 3)) ** 2 * d3.T @ bernstein_gram(n - 3) @ d3
    blocks = [one / float(t) ** 5 for t in durations]
    size = n + 1
    out = np.zeros((len(blocks) * size, len(blocks) * size))
    for i, b in enumerate(blocks):
        out[i * size : (i + 1) * size, i * size : (i + 1) * size] = b
    return out


def continuity(n: int, durations: np.ndarray, order: int = 2) -> np.ndarray:
    """``[rows, S(n+1)]`` equality rows (= 0) of one coordinate: value and the first
    ``order`` time derivatives agree at every join; zero velocity and acceleration (the
    derivatives up to ``order``) at both ends (the arm starts and stops at rest)."""
    s, size = len(durations), n + 1
    rows = []

    def derivative_row(piece: int, r: int, end: bool) -> np.ndarray:
        row = np.zeros(s * size)
        coef = factorial(n) / factorial(n - r) / float(durations[piece]) ** r
        d = difference(n, r)[-1 if end else 0]  # the r-th difference at s = 1 or s = 0
        row[piece * size : (piece + 1) * size] = coef * d
        return row

    for i in range(s - 1):
        for r in range(order + 1):
            rows.append(derivative_row(i, r, True) - derivative_row(i + 1, r, False))
    for r in range(1, order + 1):
        rows.append(derivative_row(0, r, False))
        rows.append(derivative_row(s - 1, r, True))
    return np.array(rows)


def endpoints(n: int, pieces: int) -> np.ndarray:
    """``[2, S(n+1)]`` rows selecting the curve's first and last control points."""
    out = np.zeros((2, pieces * (n + 1)))
    out[0, 0] = 1.0
    out[1, -1] = 1.0
    return out


def bezier_points(ctrl: jax.Array, s: jax.Array, r: int = 0) -> jax.Array:
    """Σ_k Δʳ P_k B_k^{n−r}(s) · n!/(n − r)! of control points ``ctrl [..., n + 1, 3]`` at
    parameters ``s [M]`` → ``[..., M, 3]`` (a derivative in s; divide by Tʳ for time)."""
    n = ctrl.shape[-2] - 1
    d = jnp.asarray(difference(n, r), ctrl.dtype)
    pts = jnp.einsum("jk,...kd->...jd", d, ctrl) * (factorial(n) / factorial(n - r))
    basis = bernstein_basis(jnp.asarray(s, ctrl.dtype), n - r + 1)  # [M, n − r + 1]
    return jnp.einsum("mj,...jd->...md", basis, pts)


def sample(ctrl: jax.Array, durations: jax.Array, per_piece: int) -> dict:
    """The curve at ``per_piece`` parameters per piece (both ends included): time ``[S·M]``,
    position, velocity and acceleration ``[S·M, 3]``."""
    s = jnp.linspace(0.0, 1.0, per_piece)
    start = jnp.concatenate([jnp.zeros(1), jnp.cumsum(durations)[:-1]])
    t = start[:, None] + durations[:, None] * s[None]
    out = dict(time=t.reshape(-1))
    for name, r in (("position", 0), ("velocity", 1), ("acceleration", 2)):
        x = bezier_points(ctrl, s, r) / durations[:, None, None] ** r
        out[name] = x.reshape(-1, 3)
    return out


def at_times(ctrl: jax.Array, durations: jax.Array, t: jax.Array) -> dict:
    """Position, velocity and acceleration ``[N, 3]`` at times ``t [N]`` (clamped to the
    curve's span; a join belongs to the later piece)."""
    ends = jnp.cumsum(durations)
    starts = ends - durations
    t = jnp.clip(t, 0.0, ends[-1])
    piece = jnp.clip(jnp.searchsorted(ends, t, side="right"), 0, durations.shape[0] - 1)
    s = jnp.clip((t - starts[piece]) / durations[piece], 0.0, 1.0)
    out = dict(time=t)
    for name, r in (("position", 0), ("velocity", 1), ("acceleration", 2)):
        one = jax.vmap(lambda c, si, r=r: bezier_points(c, si[None], r)[0])(ctrl[piece], s)
        out[name] = one / durations[piece][:, None] ** r
    return out

"""Safe corridors: one convex polytope per path segment that excludes every α-ball.

The paper's planner keeps the held object out of the union of balls B_j = {x : ‖x − c_j‖ <
ρ_j} around the scene points (c_j a point, ρ_j its α-buffer radius; SplatNav's ellipsoids
are balls here). For a segment [a, b] of a seed path that clears every ball, ball j gives
one half-space, tangent to the ball at its point nearest the segment:

    p_j = the point of [a, b] nearest c_j,   n_j = (c_j − p_j) / ‖c_j − p_j‖,
    H_j = {x : n_j · x ≤ n_j · c_j − ρ_j − m}        (m ≥ 0: a margin).

H_j contains the segment (every x on it has n_j·x ≤ n_j·p_j, since p_j is the projection
of c_j, and n_j·p_j = n_j·c_j − ‖c_j − p_j‖ < n_j·c_j − ρ_j − m when the segment clears
the ball by more than m) and excludes the ball (every y in B_j has n_j·y > n_j·c_j − ρ_j).
Planes are added greedily, nearest ball first; a ball that lies wholly beyond an earlier
plane (n_k·c_j − ρ_j ≥ n_k·c_k − ρ_k) is excluded already and adds none — SplatNav's
pruning of redundant planes. The workspace box closes the polytope. Everything is
vectorised over balls and vmapped over segments (``max_planes`` fixed: one program).
"""

from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from jaxrisk.maps.buffer import Buffer
from jaxrisk.maps.radius import Crossing
from jaxrisk.maps.riskmap import RiskMap

# planes sit this much (relative to their offset) inside the tangent plane, so that the
# float32 construction never leaves a ball a rounding error inside: the float64
# certificate then holds at the margin asked for
SLOP = 1e-6


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Balls:
    """The obstacles: ``centres [P, 3]``, ``radii [P]`` metres, ``usable [P]`` (false:
    not an obstacle — a weight-0 slot or a ball of radius 0)."""

    centres: jax.Array
    radii: jax.Array
    usable: jax.Array


def host_float64(tree):
    """A pytree (:class:`Balls`, :class:`Corridor`) as NumPy arrays, floats in float64: the
    host's exact certificate (:func:`hull_bound`) is computed on it."""

    def host(x):
        x = np.asarray(x)
        return x.astype(np.float64) if np.issubdtype(x.dtype, np.floating) else x

    return jax.tree_util.tree_map(host, tree)


def balls_of(rmap: RiskMap, buffer: Buffer, held: int = 0) -> Balls:
    """The α-balls of a map's points for held object ``held``.

    A point safe at contact (radius 0) is no obstacle; a never-safe point (radius +∞) is
    kept with an infinite radius, so that every position is inside it (the planner then
    refuses the map, naming the point); so is every point of a map built from corrupt
    features (as :func:`~jaxrisk.clearance` has it: corruption never looks safe).
    """
    radius = buffer.radius[held]
    never = buffer.status[held] == Crossing.NEVER
    if rmap.corrupt is not None:
        never = never | rmap.corrupt
    usable = (rmap.weight > 0) & ((radius > 0) | never)
    radius = jnp.where(never, jnp.inf, radius)
    return Balls(rmap.points, jnp.where(usable, radius, 0.0), usable)


def nearest_on_segment(a: jax.Array, b: jax.Array, points: jax.Array) -> jax.Array:
    """The point of the segment [a, b] nearest each of ``points [P, 3]`` → ``[P, 3]``."""
    ab = b - a
    t = jnp.clip((points - a) @ ab / jnp.maximum(ab @ ab, 1e-30), 0.0, 1.0)
    return a + t[:, None] * ab


def _array_module(*arrays):
    return jnp if any(isinstance(a, jax.Array | jax.core.Tracer) for a in arrays) else np


def point_clearance(x, balls: Balls):
    """min_j ‖x − c_j‖ − ρ_j of positions ``x [..., 3]`` (+inf without balls); NumPy in
    (float64 on the host), NumPy out; JAX in, JAX out (traceable)."""
    xp = _array_module(x, balls.centres)
    d = xp.linalg.norm(x[..., None, :] - balls.centres, axis=-1)
    return xp.min(xp.where(balls.usable, d - balls.radii, xp.inf), axis=-1)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Corridor:
    """Safe polytopes of ``S`` segments: {x : normals · x ≤ offsets}.

    Attributes:
        normals: ``[S, K, 3]`` outward unit normals (ball planes first, then the 6 box
            planes; unused slots are 0 · x ≤ 1).
        offsets: ``[S, K]``.
        ball: ``[S, K]`` int32 index of the ball each plane comes from (−1: box or unused).
        planes: ``[S]`` ball planes used.
        left: ``[S]`` balls not excluded after ``max_planes`` planes (0: the polytope
            excludes every ball).
        gap: ``[S]`` the segment's exact clearance to the nearest ball.
        nearest: ``[S]`` int32 that ball (−1: none).
        margin: m, metres (static).
    """

    normals: jax.Array
    offsets: jax.Array
    ball: jax.Array
    planes: jax.Array
    left: jax.Array
    gap: jax.Array
    nearest: jax.Array
    margin: float = field(metadata=dict(static=True), default=0.0)


def safe_polytope(
    a: jax.Array,
    b: jax.Array,
    balls: Balls,
    lo: jax.Array,
    hi: jax.Array,
    max_planes: int,
    margin: float = 0.0,
) -> dict:
    """The polytope of one segment [a, b] (module docstring): planes ``[K + 6]``."""
    centres, radii = balls.centres, balls.radii
    foot = nearest_on_segment(a, b, centres)
    away = centres - foot
    dist = jnp.linalg.norm(away, axis=-1)
    normal = away / jnp.maximum(dist, 1e-12)[:, None]  # [P, 3]
    gap = jnp.where(balls.usable, dist - radii, jnp.inf)
    rim = jnp.sum(normal * centres, -1) - radii  # n_j · c_j − ρ_j: the tangent plane
    finite = jnp.isfinite(radii)

    def add(alive, _):
        j = jnp.argmin(jnp.where(alive, gap, jnp.inf))
        on = alive[j]
        n = normal[j]
        beyond = centres @ n - radii >= rim[j]  # balls wholly beyond this plane
        alive = alive & ~(on & beyond & finite)
        plane = (
            jnp.where(on, n, 0.0),
            jnp.where(on, rim[j] - margin - SLOP * (1.0 + jnp.abs(rim[j])), 1.0),
            jnp.where(on, j, -1).astype(jnp.int32),
        )
        return alive & ~(jnp.arange(alive.shape[0]) == j), plane

    alive, (normals, offsets, which) = lax.scan(add, balls.usable, None, length=max_planes)
    eye = jnp.eye(3, dtype=normals.dtype)
    box_n = jnp.concatenate([eye, -eye])
    box_d = jnp.concatenate([hi, -lo])
    nearest = jnp.argmin(gap)
    return dict(
        normals=jnp.concatenate([normals, box_n]),
        offsets=jnp.concatenate([offsets, box_d]),
        ball=jnp.concatenate([which, jnp.full(6, -1, jnp.int32)]),
        planes=jnp.sum(which >= 0).astype(jnp.int32),
        left=jnp.sum(alive).astype(jnp.int32),
        gap=gap[nearest],
        nearest=jnp.where(jnp.isfinite(gap[nearest]), nearest, -1).astype(jnp.int32),
    )


def corridor(
    path: jax.Array,
    balls: Balls,
    lo: jax.Array,
    hi: jax.Array,
    max_planes: int = 48,
    margin: float = 0.0,
) -> Corridor:
    """The safe polytope of every segment of ``path [S + 1, 3]`` → :class:`Corridor`."""
    one = lambda a, b: safe_polytope(a, b, balls, lo, hi, max_planes, margin)  # noqa: E731
    out = jax.vmap(one)(path[:-1], path[1:])
    return Corridor(**out, margin=margin)


def hull_bound(corridor: Corridor, ctrl, balls: Balls):
    """A lower bound ``[S]`` on each curve piece's clearance from its control points
    ``ctrl [S, n + 1, 3]`` (the convex-hull property): for ball j and plane k, the hull
    is at least s_k = d_k − max_i n_k·P_i inside the plane and the ball at least
    g_kj = n_k·c_j − ρ_j − d_k beyond it, so its distance is ≥ max_k (s_k + g_kj).
    NumPy in (float64: the host's certificate), NumPy out; JAX in, JAX out."""
    xp = _array_module(ctrl, corridor.normals, balls.centres)
    normals, offsets = corridor.normals, corridor.offsets  # [S, K, 3], [S, K]
    used = corridor.ball >= 0  # ball planes (box planes separate no ball)
    slack = offsets - xp.max(xp.einsum("sid,skd->sik", ctrl, normals), axis=1)  # [S, K]
    beyond = xp.einsum("pd,skd->spk", balls.centres, normals)
    beyond = beyond - balls.radii[None, :, None] - offsets[:, None, :]  # [S, P, K]
    bound = xp.max(xp.where(used[:, None], slack[:, None] + beyond, -xp.inf), axis=-1)
    return xp.min(xp.where(balls.usable[None], bound, xp.inf), axis=-1)


def trim(polytopes: Corridor, planes: int) -> Corridor:
    """The corridor with ``planes`` ball-plane slots (≥ every segment's count) and its box:
    unused slots cost the QP rows and nothing else."""
    k = polytopes.normals.shape[1] - 6
    keep = list(range(planes)) + list(range(k, k + 6))
    pick = lambda x: x[:, keep]  # noqa: E731
    return Corridor(
        pick(polytopes.normals),
        pick(polytopes.offsets),
        pick(polytopes.ball),
        polytopes.planes,
        polytopes.left,
        polytopes.gap,
        polytopes.nearest,
        polytopes.margin,
    )

"""Building a :class:`~jaxrisk.maps.costmap.CostMap`: the grid, and the nodes' values.

The map's frame value is computed exactly at the nodes of a coarse grid (``2^levels``
times the resolution), then level by level at the midpoints: a midpoint takes the
linear interpolation of its coarser neighbours where that is estimated to be good — the
second differences of the coarser values around it, over 8 (the midpoint error of a
parabola), stay below ``tolerance`` — and is computed exactly elsewhere. Where the field
is smooth (most of a scene's box) few nodes are computed; where it bends (near the
objects, where the statistic switches) every node is. ``levels=0`` computes every node.
Host side: the number of exact nodes depends on the data; they run through one
compiled program in fixed-size chunks.
"""

import jax
import jax.numpy as jnp
import numpy as np

from jaxrisk.core import checks
from jaxrisk.core.budget import check_budget
from jaxrisk.maps.costmap import CostMap, node_positions
from jaxrisk.maps.query import map_frame_values
from jaxrisk.maps.riskmap import RiskMap

NODES_PER_CALL = 4096  # nodes per compiled build call (one program whatever the grid)
NODE_BYTES = 48  # a node's position (float64) and refinement masks; + 16 per held object


def point_reach(rmap: RiskMap) -> tuple[np.ndarray, np.ndarray]:
    """The box ``(lo, hi)`` of the map's points ± its likelihood range D (host, in the
    points' precision): beyond it every point is out of reach."""
    used = np.asarray(rmap.weight) > 0
    if not used.any():
        raise ValueError("the risk map has no points: build it from an observation with depth")
    pts = np.asarray(rmap.points)[used]
    return pts.min(0) - rmap.max_distance, pts.max(0) + rmap.max_distance


def grid_box(
    rmap: RiskMap,
    resolution: float,
    bounds=None,
    height: float | None = None,
    axis: int = 2,
) -> tuple[np.ndarray, tuple[int, int, int], bool]:
    """The grid of a costmap: ``(origin [3], (nx, ny, nz), covers)`` (host side)."""
    if not (isinstance(resolution, int | float) and np.isfinite(resolution) and resolution > 0):
        raise ValueError(f"resolution must be a number of metres > 0, got {resolution!r}")
    if axis not in (0, 1, 2):
        raise ValueError(f"axis must be 0, 1 or 2 (x, y, z), got {axis!r}")
    reach = point_reach(rmap)
    if bounds is None:
        lo, hi = reach
        covers = True
    else:
        lo, hi = (np.asarray(b, np.float64) for b in bounds)
        if lo.shape != (3,) or hi.shape != (3,) or not np.all(np.isfinite([lo, hi])):
            raise ValueError(f"bounds must be ((x, y, z), (x, y, z)) finite metres, got {bounds}")
        if np.any(hi <= lo):
            raise ValueError(f"bounds must have lo < hi on every axis, got {lo} and {hi}")
        covers = bool(np.all(lo <= reach[0]) and np.all(hi >= reach[1]))
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    count = np.maximum(np.ceil((hi - lo) / resolution - 1e-9).astype(int) + 1, 2)
    if height is not None:
        if not (isinstance(height, int | float) and np.isfinite(height)):
            raise ValueError(f"height must be a finite number of metres, got {height!r}")
        lo[axis], count[axis] = height, 1
    extent = float(np.max(np.where(count > 1, hi - lo, 0.0)))
    if resolution >= extent:
        raise ValueError(
            f"resolution {resolution:g} m is not finer than the costmap's box ({extent:.3g} m "
            "along its longest side): it would be one cell — use a finer resolution"
        )
    nodes = int(np.prod(count))
    check_budget(
        f"a costmap of {count.tolist()} = {nodes:,} nodes at {resolution:g} m",
        nodes * (NODE_BYTES + 16 * rmap.m),
        "a coarser resolution or smaller bounds",
    )
    return lo.astype(np.float32), tuple(int(c) for c in count), covers


def build_costmap(
    rmap: RiskMap,
    resolution: float = 0.04,
    bounds=None,
    height: float | None = None,
    axis: int = 2,
    *,
    levels: int = 2,
    tolerance: float = 0.001,
) -> CostMap:
    """The :class:`CostMap` of ``rmap``: its frame value at every grid node.

    Args:
        rmap: the risk map (any point set, any ``m``).
        resolution: node spacing in metres.
        bounds: ``((x, y, z), (x, y, z))`` the box to cover; default the map's points ± D
            (then a query outside takes the nearest face's value, an upper bound).
        height: for a 2-D costmap, the ``axis`` coordinate of its plane (e.g. the carry
            height); its values are then used at any ``axis`` coordinate.
        axis: the axis ``height`` is along (0, 1, 2 for x, y, z).
        levels: coarse-to-fine levels (the module's docstring); 0 computes every node.
            The grid may grow by up to ``2^levels − 1`` nodes per axis past ``bounds``.
        tolerance: a midpoint is interpolated only where the estimated interpolation
            error around it (in risk) is below this; else computed exactly.

    Returns:
        A costmap whose ``values`` are :func:`~jaxrisk.maps.query.map_frame_values` at the nodes
        (exactly with ``levels=0``; elsewhere within about ``tolerance`` of it).
    """
    if not isinstance(rmap, RiskMap):
        raise TypeError(f"rmap must be a jaxrisk.RiskMap, got {type(rmap).__name__}")
    if not all(checks.concrete(x) for x in (rmap.points, rmap.weight, rmap.ctrl)):
        raise TypeError(
            "build_costmap runs on the host (how many nodes it computes depends on the "
            "values): call it outside jax.jit/vmap; its queries work inside them"
        )
    if isinstance(levels, bool) or not isinstance(levels, int) or not 0 <= levels <= 6:
        raise ValueError(f"levels must be an int in 0…6, got {levels!r}")
    if not (isinstance(tolerance, int | float) and 0 <= tolerance < 1):
        raise ValueError(f"tolerance must be a risk in [0, 1), got {tolerance!r}")
    origin, count, covers = grid_box(rmap, resolution, bounds, height, axis)
    step = 2**levels
    count = tuple(1 if n == 1 else -(-(n - 1) // step) * step + 1 for n in count)
    values = _refined(rmap, origin, count, resolution, step, tolerance)  # [nx, ny, nz, m]
    return CostMap(
        values=jnp.asarray(np.moveaxis(values, -1, 0)),
        origin=jnp.asarray(origin),
        resolution=float(resolution),
        config=rmap.config,
        covers=covers,
        plane=None if height is None else axis,
        corrupt=rmap.corrupt,
    )


@jax.jit
def _node_chunk(rmap: RiskMap, nodes: jax.Array) -> jax.Array:
    positions = jnp.broadcast_to(nodes[:, None, :], (nodes.shape[0], rmap.m, 3))
    return map_frame_values(rmap, positions).values


def _node_values(rmap: RiskMap, nodes: np.ndarray) -> np.ndarray:
    """Frame values ``[N, m]`` at nodes ``[N, 3]``, ``NODES_PER_CALL`` at a time, padded
    (a smaller batch to a power of two ≥ 256: a few compiled shapes, whatever N is)."""
    if len(nodes) == 0:
        return np.zeros((0, rmap.m), np.float32)
    size = min(NODES_PER_CALL, max(256, 1 << (len(nodes) - 1).bit_length()))
    out = []
    for start in range(0, len(nodes), size):
        chunk = nodes[start : start + size]
        pad = np.concatenate([chunk, np.repeat(chunk[-1:], size - len(chunk), axis=0)])
        out.append(np.asarray(_node_chunk(rmap, jnp.asarray(pad)))[: len(chunk)])
    return np.concatenate(out)


def _refined(rmap, origin, count, resolution, step, tolerance) -> np.ndarray:
    """Node values ``[nx, ny, nz, m]``: exact on the grid of every ``step``-th node, then
    level by level at the midpoints (exact where :func:`_near_change` says linear
    interpolation may miss by ≥ tolerance)."""
    nodes = node_positions(origin, count, resolution)  # [nx, ny, nz, 3]
    coarse = tuple(slice(None, None, step) if n > 1 else slice(None) for n in count)
    values = _node_values(rmap, nodes[coarse].reshape(-1, 3)).reshape(*nodes[coarse].shape[:3], -1)
    while step > 1:
        half = step // 2
        finer = tuple(slice(None, None, half) if n > 1 else slice(None) for n in count)
        sub = nodes[finer]  # the next grid's nodes, [a', b', c', 3]
        upsampled = values
        for ax in range(3):
            if count[ax] > 1:
                upsampled = _midpoints(upsampled, ax)
        exact = _near_change(values, tolerance, count)
        fresh = exact & ~_even(sub.shape[:3], count)  # the coarser nodes are known
        if fresh.any():
            upsampled[fresh] = _node_values(rmap, sub[fresh])
        values, step = upsampled, half
    return values


def _midpoints(v: np.ndarray, ax: int) -> np.ndarray:
    """``v`` with the linear midpoints inserted along ``ax`` (size n → 2n − 1)."""
    v = np.moveaxis(v, ax, 0)
    out = np.empty((2 * v.shape[0] - 1, *v.shape[1:]), v.dtype)
    out[0::2], out[1::2] = v, 0.5 * (v[:-1] + v[1:])
    return np.moveaxis(out, 0, ax)


def _even(shape, count) -> np.ndarray:
    """Which nodes of the next grid ``shape`` are nodes of the current one."""
    axes = [
        (np.arange(s) % 2 == 0) if count[k] > 1 else np.ones(s, bool) for k, s in enumerate(shape)
    ]
    return axes[0][:, None, None] & axes[1][None, :, None] & axes[2][None, None, :]


def _near_change(v: np.ndarray, tolerance: float, count) -> np.ndarray:
    """Nodes of the next grid whose value must be computed: those touching a current
    cell where linear interpolation is estimated to miss by ≥ ``tolerance``.

    The midpoint error of linear interpolation is about a eighth of the second
    difference V[i−1] − 2V[i] + V[i+1]; a cell's estimate is the largest of its corners'
    (over axes and held objects). Corners on the grid's faces take their inner
    neighbour's second difference; an axis of fewer than 3 nodes counts as rough."""
    rough = np.zeros(v.shape[:3], np.float32)
    for ax in range(3):
        if count[ax] == 1:
            continue
        a = np.moveaxis(v, ax, 0)
        if a.shape[0] < 3:
            second = np.full(a.shape, np.inf, np.float32)
        else:
            inner = np.abs(a[:-2] - 2 * a[1:-1] + a[2:])
            second = np.concatenate([inner[:1], inner, inner[-1:]])
        rough = np.maximum(rough, np.moveaxis(second.max(axis=-1), 0, ax) / 8)
    corner = rough
    for ax in range(3):  # the largest estimate over each cell's corners
        if count[ax] > 1:
            a = np.moveaxis(corner, ax, 0)
            corner = np.moveaxis(np.maximum(a[:-1], a[1:]), 0, ax)
    cells = corner >= tolerance  # [cells per axis]
    out = cells
    for ax in range(3):  # a next-grid node p touches cells (p − 1) // 2 and p // 2
        if count[ax] > 1:
            n = cells.shape[ax]
            p = np.arange(2 * n + 1)
            lo, hi = np.clip((p - 1) // 2, 0, n - 1), np.clip(p // 2, 0, n - 1)
            c = np.moveaxis(out, ax, 0)
            out = np.moveaxis(c[lo] | c[hi], 0, ax)
    return out

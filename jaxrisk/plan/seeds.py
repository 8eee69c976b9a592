"""Seed paths for the corridor planner: the straight line, or a search over free space.

A seed is a polyline from start to goal whose every segment clears every α-ball by more
than the margin (checked exactly: the distance from each ball's centre to the segment).
The straight line is tried first; when it is blocked, Dijkstra's search (SciPy) runs on a
grid of cubic cells over the workspace box — ``cells³`` cells in all, spread over the
box's shape (:func:`grid_shape`: a thin slab gets fine cells in its plane, one layer
across it) — connected to every neighbour, keeping the cells whose clearance exceeds the
margin plus half the longest move (then every straight move between two free cells is
clear: the clearance is 1-Lipschitz); the path is shortened greedily by line of sight,
and its segments are split into the requested number of pieces, in proportion to their
length.
Host code (NumPy/SciPy) around jitted clearance queries: a graph search is not a program
of fixed shape.
"""

import numpy as np

from jaxrisk.plan.polytopes import Balls, host_float64, point_clearance

_CHUNK = 1 << 22  # (cell, ball) pairs per clearance query


def _numpy_balls(balls: Balls) -> tuple[np.ndarray, np.ndarray]:
    use = np.asarray(balls.usable)
    return np.asarray(balls.centres, np.float64)[use], np.asarray(balls.radii, np.float64)[use]


def clearance_at(x: np.ndarray, balls: Balls) -> np.ndarray:
    """min_j ‖x − c_j‖ − ρ_j of points ``x [N, 3]`` in float64 (+inf without balls):
    :func:`~jaxrisk.plan.polytopes.point_clearance` in bounded chunks."""
    host = host_float64(balls)
    x = np.asarray(x, np.float64).reshape(-1, 3)
    if not host.usable.any():
        return np.full(len(x), np.inf)
    step = max(1, _CHUNK // len(host.radii))
    parts = [point_clearance(x[i : i + step], host) for i in range(0, len(x), step)]
    return np.concatenate(parts) if parts else np.zeros(0)


def clear_cells(grid: np.ndarray, axes: list, balls: Balls, threshold: float) -> np.ndarray:
    """``clearance_at(grid) > threshold`` for the cell centres ``grid [X, Y, Z, 3]`` on
    ``axes`` (each increasing), bit for bit, visiting each ball's cells only: the cells
    within ρ + threshold of its centre along every axis (one cell more, for rounding).
    A 141 × 109 × 3 grid against 3,072 balls: ~20× faster than every pair."""
    free = np.ones(grid.shape[:-1], bool)
    centres, radii = _numpy_balls(balls)
    for c, rho in zip(centres, radii, strict=True):
        reach = rho + threshold
        box = tuple(
            slice(
                max(int(np.searchsorted(a, c[d] - reach)) - 1, 0),
                int(np.searchsorted(a, c[d] + reach, side="right")) + 1,
            )
            for d, a in enumerate(axes)
        )
        cells = free[box]
        if cells.size:
            cells &= np.linalg.norm(grid[box] - c, axis=-1) - rho > threshold
    return free


def segment_clearance(a, b, balls: Balls) -> tuple[float, int]:
    """The exact clearance of segment [a, b] and the index (in the map) of the ball that
    sets it (−1: no ball)."""
    use = np.flatnonzero(np.asarray(balls.usable))
    if not len(use):
        return np.inf, -1
    centres, radii = _numpy_balls(balls)
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    ab = b - a
    t = np.clip((centres - a) @ ab / max(ab @ ab, 1e-30), 0.0, 1.0)
    gaps = np.linalg.norm(centres - (a + t[:, None] * ab), axis=-1) - radii
    j = int(np.argmin(gaps))
    return float(gaps[j]), int(use[j])


def blocked(path: np.ndarray, balls: Balls, margin: float) -> tuple[int, float, int] | None:
    """The first segment of ``path`` that does not clear the balls by more than ``margin``:
    ``(segment, clearance, ball)``, or None."""
    for i in range(len(path) - 1):
        gap, ball = segment_clearance(path[i], path[i + 1], balls)
        if not gap > margin:
            return i, gap, ball
    return None


def split(path: np.ndarray, pieces: int) -> np.ndarray:
    """``path`` with its segments subdivided into ``pieces`` segments in all (by length;
    every original segment keeps at least one), ``[pieces + 1, 3]``."""
    path = np.asarray(path, np.float64)
    lengths = np.linalg.norm(np.diff(path, axis=0), axis=-1)
    if len(lengths) > pieces:
        raise ValueError(
            f"the seed path has {len(lengths)} segments, more than pieces = {pieces}: "
            "ask for more pieces"
        )
    share = np.ones(len(lengths), int)
    for _ in range(pieces - len(lengths)):
        share[np.argmax(lengths / share)] += 1
    out = [path[0]]
    for i, k in enumerate(share):
        for j in range(1, k + 1):
            out.append(path[i] + (path[i + 1] - path[i]) * j / k)
    return np.array(out)


def grid_shape(lo, hi, cells: int) -> tuple[float, np.ndarray]:
    """The cubic cell size and the cells per axis of a grid of about ``cells³`` cells over
    the box ``lo…hi``: an axis shorter than a cell gets one layer, and the others share
    the cells (a 2 cm slab over a 1.3 m table: ~1 cm cells, one layer)."""
    extent = np.maximum(np.asarray(hi, np.float64) - np.asarray(lo, np.float64), 0.0)
    flat = np.zeros(3, bool)
    for _ in range(3):  # an axis thinner than the cell drops out; the others refine
        spread = extent[~flat & (extent > 0)]
        if not len(spread):
            return 1.0, np.ones(3, int)
        step = (float(np.prod(spread)) / cells**3) ** (1 / len(spread))
        thin = ~flat & (extent < step)
        if not thin.any():
            break
        flat |= thin
    shape = np.where(flat, 1, np.maximum(np.ceil(extent / step), 1)).astype(int)
    return step, shape


def grid_path(start, goal, balls: Balls, lo, hi, margin: float, cells: int) -> np.ndarray:
    """A free-space polyline from start to goal by Dijkstra's search on a grid of about
    ``cells³`` cells over the box (:func:`grid_shape`), shortened by line of sight.

    Raises:
        ValueError: no free path on the grid (the corridor cannot exist at this margin
            and resolution), naming the ball nearest the straight line.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    step, shape = grid_shape(lo, hi, cells)
    axes = [
        lo[d] + (np.arange(shape[d]) + 0.5) * step
        if shape[d] > 1
        else np.array([(lo[d] + hi[d]) / 2])
        for d in range(3)
    ]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1)
    centres = grid.reshape(-1, 3)
    moving = int(np.sum(shape > 1))  # a move spans at most √moving cells
    free = clear_cells(grid, axes, balls, margin + step * np.sqrt(max(moving, 1)) / 2).ravel()
    index = np.arange(len(centres)).reshape(shape)
    rows, cols, weights = [], [], []
    for move in np.stack(np.meshgrid(*[[-1, 0, 1]] * 3, indexing="ij"), -1).reshape(-1, 3):
        if not move.any():
            continue
        src = [slice(max(0, -m), s - max(0, m)) for m, s in zip(move, shape, strict=True)]
        dst = [slice(max(0, m), s - max(0, -m)) for m, s in zip(move, shape, strict=True)]
        a, b = index[tuple(src)].ravel(), index[tuple(dst)].ravel()
        ok = free[a] & free[b]
        rows.append(a[ok])
        cols.append(b[ok])
        weights.append(np.full(ok.sum(), step * np.linalg.norm(move)))
    n = len(centres)
    graph = coo_matrix(
        (np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
    ).tocsr()

    def entry(x):  # the nearest free cell that x reaches in a straight, clear line
        order = np.argsort(np.linalg.norm(centres - x, axis=-1))
        for c in order[free[order]][:64]:
            if segment_clearance(x, centres[c], balls)[0] > margin:
                return int(c)
        return None

    first, last = entry(np.asarray(start)), entry(np.asarray(goal))
    if first is not None and last is not None:
        dist, pred = dijkstra(graph, indices=first, return_predecessors=True)
        if np.isfinite(dist[last]):
            cells_on = [last]
            while cells_on[-1] != first:
                cells_on.append(pred[cells_on[-1]])
            polyline = [np.asarray(start), *centres[cells_on[::-1]], np.asarray(goal)]
            return shortcut(np.array(polyline, np.float64), balls, margin)
    gap, ball = segment_clearance(start, goal, balls)
    raise ValueError(
        f"no path from start to goal clears the α-balls by {margin:g} m on a {cells}-cell "
        f"grid (the straight line is blocked by ball {ball}, clearance {gap:.3f} m): the "
        "corridor cannot exist — lower the margin or α, or move start or goal"
    )


def shortcut(path: np.ndarray, balls: Balls, margin: float) -> np.ndarray:
    """Greedy line of sight: from each kept vertex, jump to the farthest vertex that a
    clear straight segment reaches."""
    keep, i = [path[0]], 0
    while i < len(path) - 1:
        j = len(path) - 1
        while j > i + 1 and not segment_clearance(path[i], path[j], balls)[0] > margin:
            j -= 1
        keep.append(path[j])
        i = j
    return np.array(keep)


def seed_path(
    start, goal, balls: Balls, lo, hi, pieces: int, margin: float = 0.0, cells: int = 32
) -> tuple[np.ndarray, str]:
    """``([pieces + 1, 3] seed, how)``: the straight line (``"line"``) if it is clear,
    else a grid search (``"search"``)."""
    line = np.array([start, goal], np.float64)
    if blocked(line, balls, margin) is None:
        return split(line, pieces), "line"
    path = grid_path(start, goal, balls, lo, hi, margin, cells)
    return split(path, max(pieces, len(path) - 1)), "search"

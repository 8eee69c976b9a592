"""A risk map as PLY files: its points with their fields, and its α-buffer balls as a mesh.

:func:`write_map_points`: one vertex per map point (x, y, z in the world frame) with
``risk`` and ``viability`` for the held object at a position, ``radius`` and ``status`` of
its α-buffer, ``prior``, ``category``, ``reason`` and ``weight`` (and an ensemble map's
``spread``). :func:`write_buffer_mesh`:
the union of balls the paper's planner avoids (SplatNav), as one triangle mesh of
icospheres — the ``max_balls`` largest finite balls, so a large map stays viewable.
:func:`export_map` writes both, with a ``map.json`` that describes them and marks the
folder as a map export, into a directory that appears whole or not at all.

A radius of −1 marks a point that is never safe (status 2, an infinite ball); viewers
cannot draw infinity.
"""

import os

import numpy as np

from jaxrisk.maps.buffer import Buffer, buffer_radii
from jaxrisk.maps.fields import held_index, map_point_fields
from jaxrisk.maps.radius import Crossing
from jaxrisk.maps.riskmap import RiskMap
from jaxrisk.writers.atomic import atomic_directory, check_output_set, write_json
from jaxrisk.writers.ply import write_ply

NEVER_RADIUS = -1.0
MAP_MARKER = "map.json"  # what the export holds; marks the folder as a map export


def _file_radius(radius: np.ndarray) -> np.ndarray:
    """A never-safe point's infinite radius as ``NEVER_RADIUS`` (viewers cannot draw ∞)."""
    return np.where(np.isfinite(radius), radius, NEVER_RADIUS).astype(np.float32)


def write_map_points(
    path: str | os.PathLike,
    rmap: RiskMap,
    position=None,
    held: int = 0,
    alpha: float = 0.1,
    buffer: Buffer | None = None,
) -> None:
    """The map's points (weight > 0) and their fields for held object ``held`` as a PLY file.

    Args:
        path: the ``.ply`` file (written atomically).
        rmap: the map.
        position: ``[3]`` world position of the held object for ``risk``/``viability``;
            None: at contact (d = 0), each point's worst case.
        held: which held object.
        alpha: the buffer level, when ``buffer`` is not given.
        buffer: precomputed :func:`buffer_radii`.
    """
    held = held_index(rmap, held)
    buffer = buffer_radii(rmap, alpha) if buffer is None else buffer
    fields = map_point_fields(rmap, position, held, alpha, buffer)
    used, points, r, where = fields["used"], fields["points"], fields["risk"], fields["where"]
    spread = (
        {} if rmap.spread is None else {"spread": np.asarray(rmap.spread[held], np.float32)[used]}
    )
    write_ply(
        path,
        dict(
            x=points[:, 0],
            y=points[:, 1],
            z=points[:, 2],
            risk=r,
            viability=1.0 - r,
            radius=_file_radius(fields["radius"]),
            status=np.asarray(buffer.status[held], np.uint8)[used],
            prior=np.asarray(rmap.prior[held], np.float32)[used],
            category=np.asarray(rmap.category, np.int32)[used],
            reason=np.asarray(rmap.reason[held], np.int32)[used],
            weight=np.asarray(rmap.weight, np.float32)[used],
        )
        | spread,
        comments=(
            f"jaxrisk risk map, held object {held}; risk and viability {where}",
            f"alpha-buffer radius at alpha = {buffer.alpha}; radius {NEVER_RADIUS}: never safe",
        ),
    )


def icosphere(subdivisions: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Unit sphere mesh: ``(vertices [V, 3], faces [F, 3])`` (12·4ᵏ-ish vertices, 20·4ᵏ faces)."""
    g = (1.0 + 5**0.5) / 2
    v = [(-1, g, 0), (1, g, 0), (-1, -g, 0), (1, -g, 0), (0, -1, g), (0, 1, g)]
    v += [(0, -1, -g), (0, 1, -g), (g, 0, -1), (g, 0, 1), (-g, 0, -1), (-g, 0, 1)]
    f = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4)]
    f += [(11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8)]
    f += [(3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    verts = [np.array(p, np.float64) / np.linalg.norm(p) for p in v]
    faces = f
    for _ in range(subdivisions):
        cache: dict[tuple[int, int], int] = {}
        finer = []
        for a, b, c in faces:
            ab, bc, ca = (_middle(verts, cache, i, j) for i, j in ((a, b), (b, c), (c, a)))
            finer += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = finer
    return np.array(verts, np.float32), np.array(faces, np.int32)


def _middle(verts: list, cache: dict, a: int, b: int) -> int:
    """Index of the unit vertex halfway between ``a`` and ``b`` (added once per edge)."""
    key = (min(a, b), max(a, b))
    if key not in cache:
        mid = verts[a] + verts[b]
        verts.append(mid / np.linalg.norm(mid))
        cache[key] = len(verts) - 1
    return cache[key]


def write_buffer_mesh(
    path: str | os.PathLike,
    rmap: RiskMap,
    held: int = 0,
    alpha: float = 0.1,
    buffer: Buffer | None = None,
    max_balls: int = 2000,
    subdivisions: int = 1,
) -> int:
    """The α-buffer balls of held object ``held`` as one triangle mesh (PLY, atomically).

    Balls of radius 0 (safe at contact) and +∞ (never safe: see the points file) are left
    out; of the rest, the ``max_balls`` largest. Each mesh vertex carries ``point`` (its
    map point's index among the weight > 0 points, as in :func:`write_map_points`) and
    ``radius``.

    Returns:
        The number of balls written.
    """
    held = held_index(rmap, held)
    if not (isinstance(max_balls, int) and max_balls >= 0):
        raise ValueError(f"max_balls must be an int ≥ 0, got {max_balls!r}")
    buffer = buffer_radii(rmap, alpha) if buffer is None else buffer
    used = np.asarray(rmap.weight) > 0
    centres = np.asarray(rmap.points, np.float32)[used]
    radius = np.asarray(buffer.radius[held], np.float32)[used]
    status = np.asarray(buffer.status[held])[used]
    drawable = np.flatnonzero((status == Crossing.CROSSES) & np.isfinite(radius) & (radius > 0))
    pick = drawable[np.argsort(-radius[drawable], kind="stable")[:max_balls]]
    sphere, faces = icosphere(subdivisions)
    v = len(sphere)
    verts = (centres[pick, None, :] + radius[pick, None, None] * sphere[None]).reshape(-1, 3)
    tris = (faces[None] + v * np.arange(len(pick))[:, None, None]).reshape(-1, 3)
    write_ply(
        path,
        dict(
            x=verts[:, 0],
            y=verts[:, 1],
            z=verts[:, 2],
            point=np.repeat(pick.astype(np.int32), v),
            radius=np.repeat(radius[pick], v),
        ),
        faces=tris,
        comments=(
            f"jaxrisk alpha-buffer balls, alpha = {buffer.alpha}, held object {held}",
            f"{len(pick)} of {len(drawable)} finite balls (largest first)",
        ),
    )
    return len(pick)


def export_map(
    directory: str | os.PathLike,
    rmap: RiskMap,
    position=None,
    held: int = 0,
    alpha: float = 0.1,
    max_balls: int = 2000,
) -> dict[str, str]:
    """``points.ply``, ``buffers.ply`` and ``map.json`` of a map in ``directory``, swapped in
    whole.

    ``directory`` must be new, empty or an earlier map export (it holds ``map.json``); a
    file or any other folder is refused before any work and left as it is. A symbolic
    link is followed.

    Returns:
        ``{"points": path, "buffers": path}``.

    Raises:
        ValueError: ``directory`` is a file or a folder that is not a map export.
    """
    check_output_set(directory, MAP_MARKER, "map export", option="export_map:")
    index = held_index(rmap, held)
    buffer = buffer_radii(rmap, alpha)
    with atomic_directory(
        directory, marker=MAP_MARKER, what="map export", option="export_map:"
    ) as tmp:
        write_map_points(os.path.join(tmp, "points.ply"), rmap, position, held, alpha, buffer)
        write_buffer_mesh(os.path.join(tmp, "buffers.ply"), rmap, held, alpha, buffer, max_balls)
        about = dict(
            held=index,
            alpha=float(alpha),
            points=int(np.count_nonzero(np.asarray(rmap.weight) > 0)),
            max_balls=int(max_balls),
            files=["points.ply", "buffers.ply"],
        )
        write_json(os.path.join(tmp, MAP_MARKER), about)
    return {k: os.path.join(os.fspath(directory), f"{k}.ply") for k in ("points", "buffers")}

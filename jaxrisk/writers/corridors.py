"""A corridor plan as files: the curve densely sampled (CSV, PLY) and the polytopes (PLY).

- :func:`curve_csv`: ``time_s, x, y, z, vx, vy, vz, ax, ay, az, clearance`` every ``dt``
  (SI units; clearance: the exact distance to the union of α-balls, metres);
- :func:`write_curve_ply`: the same samples as vertices with ``time``, ``speed`` and
  ``clearance``;
- :func:`write_corridor_ply`: every safe polytope as a closed triangle mesh (its vertices
  by half-space intersection, SciPy), with the ``piece`` it belongs to;
- :func:`corridor_document`: what ``plan.json`` says of a corridor plan (the certificate).
"""

import io
import os

import numpy as np

from jaxrisk.writers.atomic import json_number
from jaxrisk.writers.ply import write_ply


def curve_csv(plan, clearance: np.ndarray) -> str:
    """The dense samples as CSV (one row every ``dt`` seconds, the last at the goal)."""
    s = plan.samples
    out = io.StringIO()
    out.write("time_s,x,y,z,vx,vy,vz,ax,ay,az,clearance\n")
    table = np.column_stack([s["time"], s["position"], s["velocity"], s["acceleration"]])
    for row, c in zip(table, clearance, strict=True):
        gap = f"{c:.6f}" if np.isfinite(c) else ""  # no ball at all: no clearance to state
        out.write(",".join(f"{v:.6f}" for v in row) + f",{gap}\n")
    return out.getvalue()


def write_curve_ply(path: str | os.PathLike, plan, clearance: np.ndarray) -> None:
    """The dense samples as a PLY point set (``time``, ``speed``, ``clearance``)."""
    p = plan.samples["position"]
    write_ply(
        path,
        dict(
            x=p[:, 0],
            y=p[:, 1],
            z=p[:, 2],
            time=plan.samples["time"],
            speed=np.linalg.norm(plan.samples["velocity"], axis=-1),
            clearance=np.where(np.isfinite(clearance), clearance, -1.0),
        ),
        comments=(f"jaxrisk corridor curve, alpha {plan.alpha:g}, margin {plan.margin:g} m",),
    )


def polytope_mesh(normals: np.ndarray, offsets: np.ndarray, inside: np.ndarray):
    """Vertices ``[V, 3]`` and triangles ``[F, 3]`` of {x : normals·x ≤ offsets}, given a
    point ``inside`` it (strictly); None if the polytope is degenerate."""
    from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

    real = np.any(normals != 0, axis=-1)
    halfspaces = np.column_stack([normals[real], -offsets[real]])
    try:
        points = HalfspaceIntersection(halfspaces, inside).intersections
        hull = ConvexHull(points)
    except (QhullError, ValueError):
        return None
    return points, hull.simplices


def write_corridor_ply(path: str | os.PathLike, plan) -> int:
    """Every piece's polytope as one mesh (vertex property ``piece``); returns how many
    polytopes were written (a degenerate one, e.g. flat against the box, is skipped)."""
    cor = plan.corridor
    normals = np.asarray(cor.normals, np.float64)
    offsets = np.asarray(cor.offsets, np.float64)
    verts, faces, piece, written = [], [], [], 0
    for i in range(normals.shape[0]):
        inside = plan.ctrl[i].mean(axis=0)  # the hull's centroid: inside the polytope
        slack = offsets[i] - normals[i] @ inside
        if not np.all(slack[np.any(normals[i] != 0, axis=-1)] > 1e-9):
            inside = 0.5 * (plan.seed[i] + plan.seed[i + 1])
        mesh = polytope_mesh(normals[i], offsets[i], inside)
        if mesh is None:
            continue
        points, tris = mesh
        faces.append(tris + sum(len(v) for v in verts))
        verts.append(points)
        piece.append(np.full(len(points), i, np.int32))
        written += 1
    if not verts:
        verts, faces, piece = [np.zeros((0, 3))], [np.zeros((0, 3), int)], [np.zeros(0, np.int32)]
    v = np.concatenate(verts)
    write_ply(
        path,
        dict(x=v[:, 0], y=v[:, 1], z=v[:, 2], piece=np.concatenate(piece)),
        np.concatenate(faces).astype(np.int32),
        comments=(f"jaxrisk safe corridor: {written} polytopes",),
    )
    return written


def corridor_document(plan) -> dict:
    """The certificate and shape of a corridor plan, for ``plan.json``."""
    return dict(
        alpha=plan.alpha,
        margin_m=plan.margin,
        certified=plan.certified,
        clearance_bound_m=json_number(plan.clearance_bound),
        clearance_sampled_m=json_number(plan.clearance_sampled),
        seed=plan.seed_kind,
        pieces=int(plan.ctrl.shape[0]),
        degree=int(plan.ctrl.shape[1] - 1),
        planes_per_piece=[int(x) for x in np.asarray(plan.corridor.planes)],
        duration_s=float(np.sum(plan.durations)),
        length_m=plan.length,
        jerk_m2_s5=plan.jerk,
        map_risk=plan.risk,
        qp=dict(converged=plan.converged, iterations=plan.iterations),
        dt_s=float(np.diff(plan.samples["time"])[0]) if len(plan.samples["time"]) > 1 else 0.0,
        notes=list(plan.notes),
    )

"""The corridor planner's picture: two sections through the scene at the start.

Across the map's axis of least spread (the table top seen from above) and along it
through start and goal (the curve's profile over the objects): every α-ball the plane cuts
(a disc of radius √(ρ² − δ²), δ its centre's distance to the plane), every piece's safe
polytope cut by the same plane (a polygon), the seed path and the curve projected into
it, start and goal. NumPy, SciPy and OpenCV only.
"""

import cv2
import numpy as np

FONT = cv2.FONT_HERSHEY_SIMPLEX
BALL_RGB = (230, 80, 60)
CORRIDOR_RGB = (40, 110, 220)
CURVE_RGB = (0, 0, 0)
SEED_RGB = (255, 0, 255)


def _plane_cut(plan, balls, origin, u, v) -> dict:
    """Discs, polygons and paths in the plane through ``origin`` spanned by unit ``u, v``:
    coordinates (a, b) = ((x − o)·u, (x − o)·v); paths are projected into it."""
    from scipy.spatial import HalfspaceIntersection, QhullError

    w = np.cross(u, v)
    flat = lambda x: np.stack([(x - origin) @ u, (x - origin) @ v], -1)  # noqa: E731
    use = np.asarray(balls.usable)
    centres = np.asarray(balls.centres, np.float64)[use]
    radii = np.asarray(balls.radii, np.float64)[use]
    cut = radii**2 - ((centres - origin) @ w) ** 2
    hit = (cut > 0) & np.isfinite(radii)
    polygons = []
    normals = np.asarray(plan.corridor.normals, np.float64)
    offsets = np.asarray(plan.corridor.offsets, np.float64)
    for i in range(normals.shape[0]):
        real = np.any(normals[i] != 0, axis=-1)
        n2 = np.stack([normals[i][real] @ u, normals[i][real] @ v], -1)
        d2 = offsets[i][real] - normals[i][real] @ origin
        inside = flat(0.5 * (plan.seed[i] + plan.seed[i + 1]))
        level = np.linalg.norm(n2, axis=-1) < 1e-9  # planes parallel to the section
        if np.any(level & (d2 < 0)) or not np.all(n2[~level] @ inside < d2[~level]):
            continue  # the section misses this polytope, or no interior point to start from
        try:
            hs = HalfspaceIntersection(np.column_stack([n2[~level], -d2[~level]]), inside)
        except (QhullError, ValueError):
            continue
        pts = hs.intersections
        centre = pts.mean(axis=0)
        polygons.append(pts[np.argsort(np.arctan2(*(pts - centre).T[::-1]))])
    return dict(
        discs=np.column_stack([flat(centres[hit]), np.sqrt(cut[hit])]),
        polygons=polygons,
        curve=flat(plan.samples["position"]),
        seed=flat(plan.seed),
        start=flat(plan.start),
        goal=flat(plan.goal),
    )


def section(plan, balls, points) -> dict:
    """What :func:`corridor_figure` draws (host arrays): two cuts through the start — the
    plane across the map's axis of least spread (a table top seen from above) and the
    plane along it containing start and goal (the curve's profile over the objects)."""
    points = np.asarray(points, np.float64)
    axis = int(np.argmin(np.ptp(points, axis=0)))
    normal = np.eye(3)[axis]
    keep = [a for a in range(3) if a != axis]
    along = plan.goal - plan.start
    along = along - (along @ normal) * normal
    along = along / np.linalg.norm(along) if np.linalg.norm(along) > 1e-9 else np.eye(3)[keep[0]]
    names = "xyz"
    top = _plane_cut(plan, balls, plan.start, np.eye(3)[keep[0]], np.eye(3)[keep[1]])
    side = _plane_cut(plan, balls, plan.start, along, normal)
    top.update(
        points=np.stack([points[:, keep[0]], points[:, keep[1]]], -1) - plan.start[keep],
        label=f"{names[axis]} = {plan.start[axis]:.3f} m: {names[keep[0]]} right, "
        f"{names[keep[1]]} down",
    )
    rel = points - plan.start
    side.update(
        points=np.stack([rel @ along, rel @ normal], -1),
        label=f"through start and goal: along the path right, {names[axis]} down",
    )
    return dict(top=top, side=side)


def _panel(data: dict, size: int) -> np.ndarray:
    """One cut as BGR uint8 ``[size, size, 3]``."""
    every = np.concatenate([data["points"], data["curve"], data["seed"]])
    lo, hi = every.min(0), every.max(0)
    span = float(max(hi - lo)) or 1.0
    pad = 20
    scale = (size - 2 * pad) / span

    def uv(x):
        return (pad + (np.asarray(x, np.float64) - lo) * scale).round().astype(np.int32)

    img = np.full((size, size, 3), 255, np.uint8)
    for x, y in uv(data["points"]):
        cv2.circle(img, (int(x), int(y)), 1, (190, 190, 190), -1)
    overlay = img.copy()
    for c in data["discs"]:
        x, y = uv(c[:2])
        cv2.circle(overlay, (int(x), int(y)), max(1, int(round(c[2] * scale))), BALL_RGB[::-1], -1)
    cv2.addWeighted(overlay, 0.45, img, 0.55, 0.0, dst=img)
    overlay = img.copy()
    for poly in data["polygons"]:
        cv2.polylines(overlay, [uv(poly)], True, CORRIDOR_RGB[::-1], 1, cv2.LINE_AA)
    cv2.addWeighted(overlay, 0.5, img, 0.5, 0.0, dst=img)
    cv2.polylines(img, [uv(data["seed"])], False, SEED_RGB[::-1], 1, cv2.LINE_AA)
    cv2.polylines(img, [uv(data["curve"])], False, CURVE_RGB[::-1], 2, cv2.LINE_AA)
    for key in ("start", "goal"):
        x, y = uv(data[key])
        cv2.circle(img, (int(x), int(y)), 5, (0, 0, 0), -1, cv2.LINE_AA)
        cv2.putText(img, key, (int(x) + 6, int(y) - 6), FONT, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, data["label"], (8, size - 6), FONT, 0.38, (0, 0, 0), 1, cv2.LINE_AA)
    return img


def corridor_figure(data: dict, title: str, size: int = 420) -> np.ndarray:
    """The two cuts side by side over a title and a legend → RGB uint8: discs red (the
    α-balls the plane cuts), polygons blue (each piece's safe polytope, cut), seed magenta,
    curve black (projected into the plane)."""
    gap = np.full((size, 6, 3), 255, np.uint8)
    row = np.concatenate([_panel(data["top"], size), gap, _panel(data["side"], size)], axis=1)
    size = row.shape[1]
    key = np.full((60, size, 3), 255, np.uint8)
    cv2.putText(key, title, (8, 18), FONT, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    x = 8
    for name, color, fill in (
        ("alpha-balls (cut)", BALL_RGB, True),
        ("corridor", CORRIDOR_RGB, False),
        ("seed", SEED_RGB, False),
        ("curve", CURVE_RGB, False),
    ):
        if fill:
            cv2.circle(key, (x + 8, 42), 7, color[::-1], -1, cv2.LINE_AA)
        else:
            cv2.line(key, (x, 42), (x + 18, 42), color[::-1], 2, cv2.LINE_AA)
        cv2.putText(key, name, (x + 24, 46), FONT, 0.42, (0, 0, 0), 1, cv2.LINE_AA)
        x += 40 + 8 * len(name)
    return np.concatenate([row, key])[..., ::-1].copy()

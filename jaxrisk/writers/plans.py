"""A plan as files: ``plan.csv``, ``plan.json`` and ``plan.png`` (NumPy and OpenCV only).

``plan.json`` is strict JSON: a clearance of −inf (a never-safe ball) is ``null``.

The picture has two panels: the camera's view (the scene's risk at a fixed distance,
turbo-coloured, with the sampled candidates, the chosen path, the straight line, start
and goal projected into it) and a top view of the map's 3-D points coloured alike, with
the same paths; a legend and a colour bar underneath.
"""

import csv
import io

import cv2
import numpy as np

from jaxrisk.writers.atomic import json_number
from jaxrisk.writers.media import colorize

PLAN_RGB = (255, 255, 255)
LINE_RGB = (255, 0, 255)
SAMPLE_RGB = (200, 200, 200)
FONT = cv2.FONT_HERSHEY_SIMPLEX


def plan_csv(states: np.ndarray, values: np.ndarray, valid: np.ndarray, clearance=None) -> str:
    """One row per waypoint: ``step,x,y,z,risk,valid[,clearance]`` (step 0 is the start)."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    header = ["step", "x", "y", "z", "risk", "valid"]
    writer.writerow(header + ([] if clearance is None else ["clearance"]))
    for i, (x, v, ok) in enumerate(zip(states, values, valid, strict=True)):
        row = [i, *(f"{c:.6f}" for c in x), f"{v:.6f}", int(ok)]
        if clearance is not None:
            row.append(_number(clearance[i]))
        writer.writerow(row)
    return out.getvalue()


def path_document(path: dict, goal) -> dict:
    """A :func:`~jaxrisk.plan.outcome.path_values` dict as strict JSON (−inf clearance: null)."""
    steps = []
    for i, (x, v, ok) in enumerate(
        zip(path["positions"], path["values"], path["valid"], strict=True)
    ):
        step = dict(step=i, position=[round(float(c), 6) for c in x], risk=float(v), valid=bool(ok))
        if "clearance" in path:
            step["clearance"] = json_number(path["clearance"][i])
        steps.append(step)
    doc = dict(
        risk=path["risk"],
        length=path["length"],
        goal_miss=float(np.linalg.norm(np.asarray(path["positions"][-1]) - np.asarray(goal))),
        steps=steps,
    )
    if "min_clearance" in path:
        doc["min_clearance"] = json_number(path["min_clearance"])
    return doc


def _number(x: float) -> str:
    """CSV text of a clearance: −inf (inside a never-safe ball) is written as ``-inf``."""
    return f"{x:.6f}" if np.isfinite(x) else ("-inf" if x < 0 else "inf")


def project(points: np.ndarray, intrinsics, world_to_camera=None) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates ``[..., 2]`` of world points ``[..., 3]`` and whether each is in front."""
    p = np.asarray(points, np.float64)
    if world_to_camera is not None:
        p = p @ np.asarray(world_to_camera)[:3, :3].T + np.asarray(world_to_camera)[:3, 3]
    fx, fy, cx, cy = (float(v) for v in intrinsics)
    z = p[..., 2]
    front = z > 1e-6
    zs = np.where(front, z, 1.0)
    uv = np.stack([fx * p[..., 0] / zs + cx, fy * p[..., 1] / zs + cy], -1)
    return uv, front


def _polyline(img, uv, front, color, thickness, scale=1.0):
    pts = (uv[front] * scale).round().astype(np.int32)
    if len(pts) >= 2:
        cv2.polylines(img, [pts], False, color[::-1], thickness, cv2.LINE_AA)


def _marker(img, uv, color, label, scale=1.0):
    x, y = (int(round(c * scale)) for c in uv)
    cv2.circle(img, (x, y), 5, (0, 0, 0), -1, cv2.LINE_AA)
    cv2.circle(img, (x, y), 4, color[::-1], -1, cv2.LINE_AA)
    cv2.putText(img, label, (x + 6, y - 6), FONT, 0.45, (0, 0, 0), 2, cv2.LINE_AA)
    cv2.putText(img, label, (x + 6, y - 6), FONT, 0.45, (255, 255, 255), 1, cv2.LINE_AA)


MAX_SAMPLES = 48  # candidates drawn (evenly picked), translucent


def _draw_paths(img, to_uv, paths: dict, scale=1.0) -> None:
    """Candidates thin translucent grey, the straight line magenta, the plan white; start
    and goal. ``img`` is BGR and drawn on in place."""
    samples = np.asarray(paths["samples"])
    picks = np.linspace(0, len(samples) - 1, min(len(samples), MAX_SAMPLES)).round().astype(int)
    overlay = img.copy()
    for sample in samples[np.unique(picks)]:
        uv, front = to_uv(sample)
        _polyline(overlay, uv, front, SAMPLE_RGB, 1, scale)
    cv2.addWeighted(overlay, 0.45, img, 0.55, 0.0, dst=img)
    for key, color, width in (("line", LINE_RGB, 2), ("plan", PLAN_RGB, 3)):
        uv, front = to_uv(paths[key])
        _polyline(img, uv, front, (0, 0, 0), width + 2, scale)
        _polyline(img, uv, front, color, width, scale)
    for key in ("start", "goal"):
        uv, front = to_uv(paths[key][None])
        if front[0]:
            _marker(img, uv[0], (255, 255, 0), key, scale)


def camera_panel(hazard, valid, intrinsics, paths: dict, world_to_camera=None) -> np.ndarray:
    """The risk image ``[H, W]`` with the paths projected into it → RGB uint8 (small
    images are drawn at twice their size)."""
    scale = 2 if hazard.shape[0] < 320 else 1
    img = colorize(hazard, valid)[..., ::-1]  # BGR for OpenCV
    img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    _draw_paths(img, lambda x: project(x, intrinsics, world_to_camera), paths, scale)
    return img[..., ::-1].copy()


def top_panel(points, values, paths: dict, size: int = 360) -> np.ndarray:
    """The map's points seen along their axis of least spread (the table's normal, say)."""
    points = np.asarray(points, np.float64)
    every = np.concatenate([points, paths["plan"], paths["line"], paths["start"][None]])
    axes = [a for a in range(3) if a != int(np.argmin(np.ptp(points, axis=0)))]
    lo, hi = every[:, axes].min(0), every[:, axes].max(0)
    span = float(max(hi - lo)) or 1.0
    pad = 24

    def to_uv(x):
        x = np.asarray(x, np.float64)[..., axes]
        uv = pad + (x - lo) / span * (size - 2 * pad)
        return uv, np.ones(uv.shape[:-1], bool)

    img = np.full((size, size, 3), 255, np.uint8)
    colours = colorize(np.asarray(values)[None])[0][:, ::-1]  # BGR per point
    uv, _ = to_uv(points)
    for (x, y), c in zip(uv.round().astype(int), colours, strict=True):
        cv2.circle(img, (int(x), int(y)), 2, tuple(int(v) for v in c), -1)
    _draw_paths(img, to_uv, paths)
    names = "xyz"
    label = f"top view: {names[axes[0]]} right, {names[axes[1]]} down (m)"
    cv2.putText(img, label, (8, size - 8), FONT, 0.42, (0, 0, 0), 1, cv2.LINE_AA)
    return img[..., ::-1].copy()


def legend(width: int, title: str) -> np.ndarray:
    """The risk colour bar with its title, and the line styles → RGB uint8 ``[84, width, 3]``."""
    img = np.full((84, max(width, 420), 3), 255, np.uint8)
    bar = colorize(np.linspace(0, 1, 200)[None].repeat(12, 0))[..., ::-1]
    img[8:20, 10:210] = bar
    cv2.putText(img, "0", (6, 34), FONT, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, "1", (204, 34), FONT, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, title, (222, 18), FONT, 0.42, (0, 0, 0), 1, cv2.LINE_AA)
    x = 10
    for name, color, w in (
        ("candidates (last iteration)", SAMPLE_RGB, 1),
        ("straight line", LINE_RGB, 2),
        ("plan", PLAN_RGB, 3),
    ):
        cv2.line(img, (x, 62), (x + 28, 62), (0, 0, 0), w + 2, cv2.LINE_AA)
        cv2.line(img, (x, 62), (x + 28, 62), color[::-1], w, cv2.LINE_AA)
        cv2.putText(img, name, (x + 34, 66), FONT, 0.42, (0, 0, 0), 1, cv2.LINE_AA)
        x += 50 + 8 * len(name)
    return img[..., ::-1].copy()


def plan_picture(camera: np.ndarray, top: np.ndarray, title: str) -> np.ndarray:
    """The two panels side by side (same height) over the legend."""
    h = max(camera.shape[0], top.shape[0])
    panels = [_pad(camera, h), np.full((h, 6, 3), 255, np.uint8), _pad(top, h)]
    row = np.concatenate(panels, axis=1)
    key = legend(row.shape[1], title)
    if key.shape[1] > row.shape[1]:
        row = np.concatenate([row, np.full((h, key.shape[1] - row.shape[1], 3), 255, np.uint8)], 1)
    return np.concatenate([row, key])


def plan_figure(data: dict, intrinsics, title: str, world_to_camera=None) -> np.ndarray:
    """The whole picture from :func:`~jaxrisk.plan.outcome.picture_data`'s arrays."""
    paths = data["paths"]
    camera = camera_panel(data["hazard"], data["valid"], intrinsics, paths, world_to_camera)
    size = max(240, camera.shape[0])
    return plan_picture(camera, top_panel(data["points"], data["point_risk"], paths, size), title)


def _pad(img: np.ndarray, height: int) -> np.ndarray:
    if img.shape[0] == height:
        return img
    fill = np.full((height - img.shape[0], img.shape[1], 3), 255, np.uint8)
    return np.concatenate([img, fill])

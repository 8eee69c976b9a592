"""Images out: turbo-coloured risk images, frame strips and value-curve plots (PNG, atomic)."""

import os

import cv2
import numpy as np

from jaxrisk.writers.atomic import write_atomic

INVALID_GREY = (128, 128, 128)


def colorize(risk: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
    """Risk ``[H, W]`` in [0, 1] → RGB uint8 with the turbo colormap; invalid pixels grey."""
    r = np.clip(np.nan_to_num(np.asarray(risk, np.float32), nan=1.0), 0.0, 1.0)
    bgr = cv2.applyColorMap((r * 255).round().astype(np.uint8), cv2.COLORMAP_TURBO)
    rgb = bgr[..., ::-1].copy()
    if valid is not None:
        rgb[~np.asarray(valid, bool)] = INVALID_GREY
    return rgb


def write_png(path: str | os.PathLike, rgb: np.ndarray) -> None:
    """Write an RGB uint8 image as PNG, atomically."""
    ok, data = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]))
    if not ok:
        raise ValueError(f"cannot encode an image of shape {rgb.shape} as PNG")
    write_atomic(path, data.tobytes())


def strip(images: list[np.ndarray], gap: int = 4) -> np.ndarray:
    """Images of equal height side by side with white gaps."""
    h = images[0].shape[0]
    space = np.full((h, gap, 3), 255, np.uint8)
    parts = []
    for img in images:
        parts += [img, space]
    return np.concatenate(parts[:-1], axis=1)


def _palette(k: int) -> list[tuple[int, int, int]]:
    ramp = cv2.applyColorMap(
        np.linspace(0, 255, max(k, 2)).astype(np.uint8)[:, None], cv2.COLORMAP_TURBO
    )
    return [tuple(int(c) for c in ramp[i, 0]) for i in range(k)]  # BGR


def plot_curves(values, labels: list[str], title: str, size=(420, 720)) -> np.ndarray:
    """Line plot of ``values[k][t]`` (risk per frame; rows may differ in length, NaN leaves a
    gap) for k rollouts → RGB uint8."""
    h, w = size
    img = np.full((h, w, 3), 255, np.uint8)
    left, right, top, bottom = 60, 170, 40, 50
    x0, x1, y0, y1 = left, w - right, h - bottom, top
    cv2.rectangle(img, (x0, y1), (x1, y0), (0, 0, 0), 1)
    values = [np.asarray(v, np.float64) for v in values]
    k, t = len(values), max((len(v) for v in values), default=1)
    font = cv2.FONT_HERSHEY_SIMPLEX
    for v in np.linspace(0, 1, 6):
        y = int(y0 + (y1 - y0) * v)
        cv2.line(img, (x0 - 4, y), (x0, y), (0, 0, 0), 1)
        cv2.putText(img, f"{v:.1f}", (x0 - 45, y + 4), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    for f in range(t):
        x = int(x0 + (x1 - x0) * f / max(t - 1, 1))
        cv2.line(img, (x, y0), (x, y0 + 4), (0, 0, 0), 1)
        if t <= 20 or f % max(1, t // 10) == 0:
            cv2.putText(img, str(f), (x - 5, y0 + 18), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, "frame", ((x0 + x1) // 2 - 20, h - 12), font, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, title, (x0, 25), font, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    for i, (row, label, color) in enumerate(zip(values, labels, _palette(k), strict=True)):
        runs, run = [], []
        for f, v in enumerate(row):
            if np.isfinite(v):
                x = int(x0 + (x1 - x0) * f / max(t - 1, 1))
                run.append([x, int(y0 + (y1 - y0) * np.clip(v, 0, 1))])
            elif run:
                runs.append(run)
                run = []
        runs += [run] if run else []
        for run in runs:
            pts = np.array(run, np.int32)
            if len(pts) == 1:
                cv2.circle(img, tuple(pts[0]), 2, color, -1, cv2.LINE_AA)
            cv2.polylines(img, [pts], False, color, 2, cv2.LINE_AA)
        ly = top + 18 * i + 10
        cv2.line(img, (x1 + 10, ly), (x1 + 30, ly), color, 2)
        cv2.putText(img, label, (x1 + 36, ly + 4), font, 0.42, (0, 0, 0), 1, cv2.LINE_AA)
    return img[..., ::-1].copy()

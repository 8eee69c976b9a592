"""Pictures of one frame's scores: risk with a colour bar, overlay, reasons and categories
with legends (RGB uint8 arrays; :func:`jaxrisk.writers.media.write_png` writes them).

Colours: risk in turbo, 0 (safe, blue) to 1 (risky, red), pixels without depth grey. In the
reason picture the original authors' special colours are kept — unknown object black,
pair never rated white, rated without a reason grey — and pixels without depth are dark
grey; categories get fixed hues by id, unknown black.
"""

import colorsys

import cv2
import numpy as np

from jaxrisk.core.prior import MISSING_PAIR, NO_REASON, UNKNOWN_OBJECT
from jaxrisk.writers.media import INVALID_GREY, colorize

FONT = cv2.FONT_HERSHEY_SIMPLEX
NO_DEPTH = (64, 64, 64)
NO_DEPTH_ID = -100  # the legend entry of pixels without depth
SPECIAL_REASONS = {
    UNKNOWN_OBJECT: ("unknown object", (0, 0, 0)),
    MISSING_PAIR: ("pair not rated", (255, 255, 255)),
    NO_REASON: ("no reason given", (128, 128, 128)),
    NO_DEPTH_ID: ("no depth", NO_DEPTH),
}


def enlarge(img: np.ndarray, min_height: int = 240) -> np.ndarray:
    """Nearest-neighbour upscale by an integer factor to at least ``min_height`` rows."""
    k = max(1, -(-min_height // img.shape[0]))
    return img if k == 1 else np.repeat(np.repeat(img, k, axis=0), k, axis=1)


def _label(img, text, xy, scale=0.42, colour=(0, 0, 0)) -> None:
    cv2.putText(img, text, xy, FONT, scale, colour, 1, cv2.LINE_AA)


def colour_bar(height: int, title: str = "risk") -> np.ndarray:
    """A vertical turbo bar, 1 = risky at the top, 0 = safe at the bottom, labelled, with the
    grey of pixels without depth → RGB ``[height, 96, 3]``."""
    img = np.full((max(height, 120), 96, 3), 255, np.uint8)
    h = img.shape[0]
    top, bottom = 22, h - 40
    ramp = np.linspace(1, 0, bottom - top)[:, None].repeat(14, 1)
    img[top:bottom, 8:22] = colorize(ramp)
    _label(img, title, (8, 14), 0.45)
    _label(img, "1 risky", (26, top + 8))
    _label(img, "0 safe", (26, bottom))
    img[h - 26 : h - 14, 8:22] = INVALID_GREY
    _label(img, "no depth", (26, h - 15), 0.38)
    return img


def _beside(left: np.ndarray, right: np.ndarray, gap: int = 4) -> np.ndarray:
    h = max(left.shape[0], right.shape[0])
    pad = lambda x: np.concatenate(  # noqa: E731
        [x, np.full((h - x.shape[0], x.shape[1], 3), 255, np.uint8)]
    )
    return np.concatenate([pad(left), np.full((h, gap, 3), 255, np.uint8), pad(right)], 1)


def risk_picture(risk: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Turbo risk ``[H, W]`` (invalid grey) with its colour bar."""
    img = enlarge(colorize(risk, valid))
    return _beside(img, colour_bar(img.shape[0]))


def overlay_picture(rgb: np.ndarray, risk: np.ndarray, valid: np.ndarray, alpha=0.55):
    """The risk blended over the RGB frame (pixels without depth left as they are)."""
    rgb = np.asarray(rgb, np.uint8)
    if rgb.shape[:2] != risk.shape:
        rgb = cv2.resize(rgb, risk.shape[::-1], interpolation=cv2.INTER_AREA)
    heat = colorize(risk).astype(np.float32)
    out = rgb.astype(np.float32)
    ok = np.asarray(valid, bool)
    out[ok] = (1 - alpha) * out[ok] + alpha * heat[ok]
    img = enlarge(out.round().astype(np.uint8))
    return _beside(img, colour_bar(img.shape[0]))


def hue(i: int) -> tuple[int, int, int]:
    """A fixed, well-spread colour for id ``i`` (golden-ratio hues; saturation and value
    alternate so that neighbouring hues still differ)."""
    r, g, b = colorsys.hsv_to_rgb((i * 0.618034) % 1.0, (0.8, 0.45)[i % 2], (0.95, 0.7)[i // 2 % 2])
    return int(255 * r), int(255 * g), int(255 * b)


def labelled_picture(ids: np.ndarray, entries: dict, title: str, max_entries: int = 14):
    """``ids [H, W]`` painted with ``entries`` (id → (name, RGB)) and a legend of the ids
    present, largest area first."""
    ids = np.asarray(ids)
    img = np.zeros((*ids.shape, 3), np.uint8)
    present, counts = np.unique(ids, return_counts=True)
    for i in present:
        img[ids == i] = entries.get(int(i), ("?", (255, 0, 255)))[1]
    img = enlarge(img)
    order = [int(i) for i in present[np.argsort(-counts, kind="stable")]]
    shown, more = order[:max_entries], len(order) - max_entries
    width = 16 + 8 * max([len(title)] + [len(entries.get(i, ("?",))[0]) for i in shown]) + 24
    panel = np.full(
        (max(img.shape[0], 30 + 18 * (len(shown) + 1)), min(width, 320), 3), 255, np.uint8
    )
    _label(panel, title, (6, 16), 0.45)
    for n, i in enumerate(shown):
        y = 34 + 18 * n
        name, colour = entries.get(i, ("?", (255, 0, 255)))
        cv2.rectangle(panel, (6, y - 10), (18, y + 2), colour, -1)
        cv2.rectangle(panel, (6, y - 10), (18, y + 2), (0, 0, 0), 1)
        _label(panel, name[:34], (24, y))
    if more > 0:
        _label(panel, f"+{more} more", (24, 34 + 18 * len(shown)))
    return _beside(img, panel)


def reason_picture(reason: np.ndarray, valid: np.ndarray, reasons, colours) -> np.ndarray:
    """Hazard reasons per pixel with their legend (``colours``: RGB per reason)."""
    ids = np.where(np.asarray(valid, bool), reason, NO_DEPTH_ID)
    entries = {i: (name, tuple(colours[i])) for i, name in enumerate(reasons)}
    entries.update(SPECIAL_REASONS)
    return labelled_picture(ids, entries, "hazard reason")


def category_picture(category: np.ndarray, valid: np.ndarray, names) -> np.ndarray:
    """Scene categories per pixel with their legend."""
    ids = np.where(np.asarray(valid, bool), category, NO_DEPTH_ID)
    entries = {i: (name, hue(i)) for i, name in enumerate(names) if (ids == i).any()}
    entries.update({-1: ("unknown object", (0, 0, 0)), NO_DEPTH_ID: SPECIAL_REASONS[NO_DEPTH_ID]})
    return labelled_picture(ids, entries, "scene object")


def rollout_strip(rgb, risk, valid, frames, title: str) -> np.ndarray:
    """Frames of one rollout: RGB over risk, each column labelled with its frame, a title
    line above and the labelled colour bar at the right → RGB uint8."""
    from jaxrisk.writers.media import strip

    top = strip([np.asarray(x, np.uint8) for x in rgb])
    bottom = strip([colorize(r, v) for r, v in zip(risk, valid, strict=True)])
    width = top.shape[1]
    head = np.full((22, width, 3), 255, np.uint8)
    _label(head, title, (4, 15), 0.45)
    labels = np.full((18, width, 3), 255, np.uint8)
    step = (width + 4) / len(frames)
    for n, f in enumerate(frames):
        _label(labels, f"frame {f}", (int(n * step) + 4, 13), 0.38)
    gap = np.full((4, width, 3), 255, np.uint8)
    body = np.concatenate([head, top, gap, bottom, labels])
    return _beside(body, colour_bar(body.shape[0]))


def frame_panel(rgb, risk, valid, reason, category, bundle) -> np.ndarray:
    """One frame for one held object: risk, overlay, reasons, categories in a 2 × 2 panel."""
    colours = bundle.risk_lut.colours()
    tiles = [
        risk_picture(risk, valid),
        overlay_picture(rgb, risk, valid),
        reason_picture(reason, valid, bundle.risk_lut.reasons, colours),
        category_picture(category, valid, bundle.categories),
    ]
    width = max(t.shape[1] for t in tiles)
    pad = lambda t: np.concatenate(  # noqa: E731
        [t, np.full((t.shape[0], width - t.shape[1], 3), 255, np.uint8)], 1
    )
    rows = [_beside(pad(tiles[0]), pad(tiles[1]), 8), _beside(pad(tiles[2]), pad(tiles[3]), 8)]
    gap = np.full((8, rows[0].shape[1], 3), 255, np.uint8)
    return np.concatenate([rows[0], gap, rows[1]])

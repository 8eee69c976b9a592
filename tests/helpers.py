"""Helpers shared by several test modules: float64 NumPy references (the method written
again, independently of the library: the Bézier CDF and viability, the prior's
classification and P(safe), unit vectors, trilinear interpolation, a cell's pixel
footprint) and the documentation's pages and code blocks."""

import os
import re
from math import comb

import numpy as np


def np_bezier(ctrl, d, max_d):
    """Float64 reference: Σ_k c_k C(n−1,k) tᵏ(1−t)ⁿ⁻¹⁻ᵏ, t = clip(d/D, 0, 1)."""
    ctrl = np.asarray(ctrl, np.float64)
    n = ctrl.shape[-1]
    t = np.clip(np.asarray(d, np.float64) / max_d, 0, 1)[..., None]
    k = np.arange(n)
    basis = np.array([comb(n - 1, i) for i in k]) * t**k * (1 - t) ** (n - 1 - k)
    return (ctrl * basis).sum(-1)


def footprint(cell: int, cells: int, pixels: int) -> np.ndarray:
    """Pixels whose half-pixel bilinear interpolation may use ``cell`` (either tap)."""
    s = np.clip((np.arange(pixels) + 0.5) * cells / pixels - 0.5, 0, cells - 1)
    lo = np.floor(s).astype(int)
    return (lo == cell) | (np.minimum(lo + 1, cells - 1) == cell)


def trilinear64(values: np.ndarray, origin, res: float, x: np.ndarray) -> np.ndarray:
    """Float64 trilinear interpolation of ``values [nx, ny, nz]`` at ``x [N, 3]`` (clamped)."""
    size = np.array(values.shape)
    u = np.clip((x - np.asarray(origin, np.float64)) / res, 0, size - 1)
    i0 = np.minimum(np.floor(u).astype(int), np.maximum(size - 2, 0))
    f = u - i0
    out = np.zeros(len(x))
    for corner in np.ndindex(2, 2, 2):
        c = np.array(corner)
        idx = np.minimum(i0 + c, size - 1)
        wgt = np.prod(np.where(c, f, 1 - f), axis=1)
        out += wgt * values[idx[:, 0], idx[:, 1], idx[:, 2]]
    return out


def unit(x):
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def np_classify(x, cents, cats, mode, tau, temperature=20.0, top_k=5):
    """Float64 reference: (shown category, top-1 category) with the open-set threshold.

    ``top1``/``expected`` show the nearest centroid's category, ``vote`` the category with
    the largest summed softmax weight over the top-k (ties: first in top-k order).
    """
    x = x / np.linalg.norm(x, axis=-1, keepdims=True)
    cos = x.astype(np.float64) @ cents.astype(np.float64).T
    out, near = [], []
    for row in cos:
        best = int(np.argmax(row))
        if row[best] < tau:
            out.append(-1), near.append(-1)
            continue
        near.append(int(cats[best]))
        if mode in ("top1", "expected"):
            out.append(int(cats[best]))
            continue
        idx = np.argsort(-row, kind="stable")[:top_k]
        w = np.exp(temperature * row[idx])
        w /= w.sum()
        votes = {}
        for i, wi in zip(idx, w, strict=True):
            votes.setdefault(int(cats[i]), 0.0)
            votes[int(cats[i])] += wi
        top = max(votes.values())
        out.append(next(int(cats[i]) for i in idx if votes[int(cats[i])] == top))
    return np.array(out), np.array(near)


def np_prior(x, cents, cats, p_safe, held, mode, tau, temperature=20.0, top_k=5):
    """Float64 reference of P(safe) per feature, written from the original authors'
    ``lookup_risk_lut.py`` (``_process_frame``) for ``expected``: weights =
    softmax(temperature · top-k cosines), P = Σ weights · P(held, category of centroid),
    then P = 0.5 where the best cosine is below τ; ``top1``/``vote``: P of the shown category.
    """
    x = x / np.linalg.norm(x, axis=-1, keepdims=True)
    cos = x.astype(np.float64) @ cents.astype(np.float64).T
    shown, _ = np_classify(x, cents, cats, mode, tau, temperature, top_k)
    out = np.zeros(len(x))
    for n, row in enumerate(cos):
        if mode == "expected":
            idx = np.argsort(-row, kind="stable")[:top_k]
            logits = temperature * row[idx]
            w = np.exp(logits - logits.max())
            w /= w.sum()
            out[n] = np.sum(w * p_safe[held, cats[idx]])
        else:
            out[n] = p_safe[held, shown[n]]
        if row.max() < tau or held < 0:
            out[n] = 0.5
    return out


def np_viability(ctrl, h, d, max_d, modulation, lam):
    decay = np.exp(-lam * d) if modulation == "exp" else np.exp(-(d**2))
    return np_bezier(ctrl, d, max_d) * (1 - decay * (1 - h))


# --- the documentation's pages and their code blocks ---------------------------------
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # the repository
DOCS = os.path.join(ROOT, "docs")
PAGES = ["README.md"] + sorted(
    os.path.join("docs", f) for f in os.listdir(DOCS) if f.endswith(".md")
)
BLOCK = re.compile(
    r"(<!-- not run: (?P<why>[^>]+) -->\s*\n)?```(?P<lang>\w*)[^\n]*\n(?P<code>.*?)```", re.S
)
SETUP = re.compile(r"<!-- setup: (\w+) -->")


def read_page(page: str) -> str:
    with open(os.path.join(ROOT, page), encoding="utf-8") as f:
        return f.read()


def blocks(page: str, lang: str) -> list[tuple[str, str | None]]:
    return [(m["code"], m["why"]) for m in BLOCK.finditer(read_page(page)) if m["lang"] == lang]


def command_lines(page: str):
    for code, _ in blocks(page, "bash"):
        for line in code.replace("\\\n", " ").splitlines():
            line = line.split("  #")[0].strip()
            for part in line.split("&&"):
                part = part.strip()
                if part.startswith("jaxrisk ") and not re.search(r"[\[\]|…$]|\.\.\.", part):
                    yield part

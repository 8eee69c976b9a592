"""How well a learned likelihood recovers the simulator's ground-truth hazard.

Two statistics of a (trajectory, category pair) item's control values, each compared with
the hazard by Spearman ρ over the items:

- ``risk``: 1 − g(0.15 m), the likelihood's risk at a fixed distance (what the default
  bundle's report has always given). It saturates at 1 for every pair whose clearance
  is beyond 0.15 m, and the rest depends on where the object sits along the path: even the
  targets themselves reach only ρ ≈ 0.84 on the synthetic world.
- ``clearance``: the distance where g first reaches α = 0.05 — the clearance kept in all
  but 5 % of what the targets count (frames, or closest approaches), the quantity the
  demonstrator's hazard sets. The targets reach
  ρ ≈ 0.90 here.

``ceiling`` gives either statistic of the targets themselves (a model that predicts every
item's own CDF): the best a model of the pairs can be measured at.
"""

import numpy as np
from scipy.stats import spearmanr

from jaxrisk.core.bezier import bezier_cdf
from jaxrisk.core.likelihood import RiskField
from jaxrisk.maps.radius import radius_at
from jaxrisk.train.dataset import PairSet

STATISTICS = ("risk", "clearance")


def model_ctrl(model: RiskField, pairs: PairSet) -> np.ndarray:
    """The model's control values ``[rows, n]`` of every row, in chunks."""
    return np.concatenate(
        [
            np.asarray(model(pairs.held[i : i + 4096], pairs.scene[i : i + 4096]))
            for i in range(0, len(pairs), 4096)
        ]
    )


def item_statistic(
    ctrl: np.ndarray, statistic: str, max_distance: float, distance: float, alpha: float
) -> np.ndarray:
    """``risk`` (1 − g(distance)) or ``clearance`` (g's α-crossing, +inf: never) of
    ``ctrl [items, n]``."""
    if statistic == "risk":
        d = np.full(len(ctrl), distance, np.float32)
        return 1.0 - np.asarray(bezier_cdf(ctrl, d, max_distance), np.float64)
    if statistic == "clearance":
        return np.asarray(radius_at(ctrl, alpha, max_distance)[0], np.float64)
    raise ValueError(f"statistic must be one of {STATISTICS}, got {statistic!r}")


def hazard_spearman(
    model: RiskField | None,
    pairs: PairSet,
    hazard_of,
    distance: float = 0.15,
    exclude: frozenset[str] = frozenset(),
    *,
    statistic: str = "risk",
    alpha: float = 0.05,
    max_distance: float | None = None,
) -> tuple[float, int]:
    """Spearman ρ between true hazard and the model's ``statistic`` per (trajectory, pair).

    Rows are averaged per (trajectory, scene category) first (``risk``: the rows' risks;
    ``clearance``: their control values); pairs whose scene category is in ``exclude``
    (support surfaces, trivially safe) are left out. ``model=None`` measures the targets
    themselves (the ceiling; then ``max_distance`` is needed).

    Returns:
        (ρ, number of (trajectory, pair) items).
    """
    if statistic not in STATISTICS:
        raise ValueError(f"statistic must be one of {STATISTICS}, got {statistic!r}")
    keep = ~np.isin(np.char.lower(pairs.scene_category.astype(str)), list(exclude))
    pairs = pairs.subset(keep)
    if len(pairs) < 3:
        return float("nan"), len(pairs)
    if model is None and max_distance is None:
        raise ValueError("max_distance is needed to measure the targets (model=None)")
    top = model.cfg.max_distance if model is not None else max_distance
    ctrl = model_ctrl(model, pairs) if model is not None else np.asarray(pairs.target)
    keys = [f"{t}\x00{s}" for t, s in zip(pairs.trajectory, pairs.scene_category, strict=True)]
    groups: dict[str, list[int]] = {}
    for i, k in enumerate(keys):
        groups.setdefault(k, []).append(i)
    if statistic == "risk":
        row = item_statistic(ctrl, "risk", top, distance, alpha)
        r = [float(np.mean(row[idx])) for idx in groups.values()]
    else:
        mean = np.stack([ctrl[idx].mean(0) for idx in groups.values()]).astype(np.float32)
        r = item_statistic(mean, "clearance", top, distance, alpha)
    h = [
        hazard_of(pairs.held_category[idx[0]], pairs.scene_category[idx[0]])
        for idx in groups.values()
    ]
    if np.ptp(np.asarray(h, np.float64)) == 0 or np.ptp(np.asarray(r, np.float64)) == 0:
        return float("nan"), len(groups)  # a constant side: no correlation is defined
    rho = spearmanr(h, r).statistic
    return float(rho), len(groups)

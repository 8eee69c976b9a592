"""How well a learned likelihood recovers the simulator's ground-truth hazard."""

import numpy as np
from scipy.stats import spearmanr

from jaxrisk.core.bezier import bezier_cdf
from jaxrisk.core.likelihood import RiskField

from .dataset import PairSet


def likelihood_risk(model: RiskField, pairs: PairSet, distance: float) -> np.ndarray:
    """1 − g(d) of every row at a fixed distance d."""
    ctrl = np.concatenate(
        [
            np.asarray(model(pairs.held[i : i + 4096], pairs.scene[i : i + 4096]))
            for i in range(0, len(pairs), 4096)
        ]
    )
    return 1.0 - np.asarray(
        bezier_cdf(ctrl, np.full(len(ctrl), distance, np.float32), model.cfg.max_distance)
    )


def hazard_spearman(
    model: RiskField,
    pairs: PairSet,
    hazard_of,
    distance: float = 0.15,
    exclude: frozenset[str] = frozenset(),
) -> tuple[float, int]:
    """Spearman ρ between true hazard and learned risk at ``distance``, per (trajectory, pair).

    Rows are averaged per (trajectory, scene category) first; pairs whose scene category
    is in ``exclude`` (support surfaces, trivially safe) are left out.

    Returns:
        (ρ, number of (trajectory, pair) items).
    """
    keep = ~np.isin(np.char.lower(pairs.scene_category.astype(str)), list(exclude))
    pairs = pairs.subset(keep)
    if len(pairs) < 3:
        return float("nan"), len(pairs)
    risk = likelihood_risk(model, pairs, distance)
    keys = [f"{t}\x00{s}" for t, s in zip(pairs.trajectory, pairs.scene_category, strict=True)]
    groups: dict[str, list[int]] = {}
    for i, k in enumerate(keys):
        groups.setdefault(k, []).append(i)
    r = [float(np.mean(risk[idx])) for idx in groups.values()]
    h = [
        hazard_of(pairs.held_category[idx[0]], pairs.scene_category[idx[0]])
        for idx in groups.values()
    ]
    rho = spearmanr(h, r).statistic
    return float(rho), len(groups)

"""The paired bootstrap both protocols report their 95 % intervals with.

Every method of a protocol is resampled with the *same* scene indices, so the interval of
a difference between two methods is paired (scene-to-scene spread cancels).
"""

import numpy as np

from jaxrisk.evaluate.scenes import evaluation_rng

BOOTSTRAP = 2000  # resamples of the scenes for the intervals
VALUE, TRAJECTORY = 1, 2  # each protocol's own bootstrap stream


def bootstrap_samples(scenes: int, seed: int, protocol: int = VALUE) -> np.ndarray:
    """Scene indices of the paired bootstrap ``[BOOTSTRAP, scenes]`` of one protocol."""
    return evaluation_rng(seed, 5, protocol).integers(scenes, size=(BOOTSTRAP, scenes))


def interval(values: np.ndarray) -> list[float]:
    """The central 95 % of bootstrap statistics ``[B]``: ``[low, high]``."""
    lo, hi = np.percentile(values, [2.5, 97.5])
    return [float(lo), float(hi)]

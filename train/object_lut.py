"""The object LUT: k-means centroids of each category's features (the risk LUT is built by
:mod:`jaxrisk.prior.ratings` from a ratings CSV, or :mod:`jaxrisk.prior.grades`)."""

from collections.abc import Mapping, Sequence

import numpy as np

from jaxrisk.core.geometry import unit
from jaxrisk.core.prior import ObjectLUT


def build_object_lut(
    features: Mapping[str, np.ndarray], names: Sequence[str], k: int = 5, seed: int = 0
) -> tuple[ObjectLUT, dict[str, str]]:
    """Per category, k-means with ``k`` clusters on unit features; centroids re-normalised.

    Categories with fewer than ``k`` distinct samples keep each distinct sample as a
    centroid; categories without samples get no centroid (they can never be recognised).
    Returns the LUT and a note per category that did not get ``k`` centroids.
    """
    from sklearn.cluster import KMeans

    names = tuple(names)
    cents, cats, notes = [], [], {}
    for i, name in enumerate(names):
        x = features.get(name)
        if x is None or len(x) == 0:
            notes[name] = "no samples: no centroid"
            continue
        x = unit(np.asarray(x, np.float64))
        distinct = np.unique(x.round(7), axis=0)
        if len(distinct) < k:
            notes[name] = f"{len(distinct)} distinct samples < k = {k}: samples used as centroids"
            c = distinct
        else:
            c = KMeans(n_clusters=k, n_init=4, random_state=seed).fit(x).cluster_centers_
        cents.append(unit(c))
        cats += [i] * len(c)
    if not cents:
        raise ValueError("no category has any sample")
    return ObjectLUT.create(np.concatenate(cents).astype(np.float32), np.array(cats), names), notes

"""A plan's output set, written whole: ``plan.json``, ``plan.csv``, ``plan.png``, the map's
points and α-balls in ``map/``, and the planner's own files, in one directory swap."""

import os
from collections.abc import Callable, Mapping

import numpy as np

from jaxrisk.maps.riskmap import RiskMap
from jaxrisk.writers.atomic import atomic_directory, write_atomic, write_json
from jaxrisk.writers.maps import export_map
from jaxrisk.writers.media import write_png

MARKER = "plan.json"  # marks a folder as a plan output set


def write_plan_set(
    out: str | os.PathLike,
    document: dict,
    csv_text: str,
    picture: np.ndarray,
    rmap: RiskMap,
    alpha: float,
    extra: Mapping[str, Callable[[str], object]] | None = None,
) -> list[str]:
    """Write the set into ``out`` (replacing an earlier plan set there, never anything else).

    Args:
        out: the folder.
        document: ``plan.json``.
        csv_text: ``plan.csv``.
        picture: ``plan.png``, ``[H, W, 3]`` uint8 RGB.
        rmap: the single-held map planned on: ``map/`` (points and α-buffer balls).
        alpha: the α of ``map/``'s balls.
        extra: the planner's own files: name → a function writing that path inside the set.

    Returns:
        The names written, in order.
    """
    extra = dict(extra or {})
    with atomic_directory(out, marker=MARKER, what="plan", option="--out") as tmp:
        write_json(os.path.join(tmp, MARKER), document)
        write_atomic(os.path.join(tmp, "plan.csv"), csv_text)
        write_png(os.path.join(tmp, "plan.png"), picture)
        export_map(os.path.join(tmp, "map"), rmap, alpha=alpha)
        for name, write in extra.items():
            write(os.path.join(tmp, name))
    return [MARKER, "plan.csv", "plan.png", "map/", *extra]

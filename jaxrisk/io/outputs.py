"""Score results as files: ``values.csv``, ``ranking.json``, ``images.npz`` (atomic writes).

Reads any :class:`jaxrisk.ScoreResult`-like object; imports no JAX.
"""

import csv
import io
import json
import os
from typing import TYPE_CHECKING

import numpy as np

from jaxrisk.io.atomic import write_atomic

if TYPE_CHECKING:
    from jaxrisk.core.results import ScoreResult


def values_csv(result: "ScoreResult", held_names: tuple[str, ...]) -> str:
    """One row per (rollout, frame, held object): ``rollout,frame,held,risk,valid``."""
    values = np.asarray(result.frame_values)
    valid = np.asarray(result.frame_valid)
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(["rollout", "frame", "held", "risk", "valid"])
    b, t, m = values.shape
    for i in range(b):
        for j in range(t):
            for k in range(m):
                writer.writerow(
                    [i, j, held_names[k], f"{values[i, j, k]:.6f}", int(valid[i, j, k])]
                )
    return out.getvalue()


def ranking_json(result: "ScoreResult", held_names: tuple[str, ...]) -> str:
    """Per held object: rollouts from safest to riskiest with their trajectory risk."""
    traj = np.asarray(result.trajectory_values)
    valid = np.asarray(result.trajectory_valid)
    order = np.asarray(result.ranking)
    doc = {
        name: [
            {"rollout": int(i), "risk": float(traj[i, k]), "valid": bool(valid[i, k])}
            for i in order[:, k]
        ]
        for k, name in enumerate(held_names)
    }
    return json.dumps(doc, indent=1)


def write_result(
    out_dir: str | os.PathLike,
    result: "ScoreResult",
    held_names: tuple[str, ...],
    bundle=None,
) -> list[str]:
    """Write ``values.csv`` and ``ranking.json`` (and ``images.npz`` if present) to ``out_dir``.

    Held names are made unique (``name``, ``name-2``, ...). ``images.npz`` holds the float
    and id arrays of :class:`jaxrisk.RiskImages` and, with ``bundle``, the id → name tables:
    ``category_names`` (ids 0…q−1; −1 unknown), ``reason_names`` (ids 0…; −1 no reason,
    −2 pair not rated, −3 unknown object), ``reason_colours`` and ``held_names``.
    """
    from jaxrisk.io.streaming import unique_names

    held_names = tuple(unique_names(list(held_names)))
    paths = []
    for name, text in (
        ("values.csv", values_csv(result, held_names)),
        ("ranking.json", ranking_json(result, held_names)),
    ):
        path = os.path.join(out_dir, name)
        write_atomic(path, text)
        paths.append(path)
    if result.images is not None:
        buf = io.BytesIO()
        arrays = {k: np.asarray(v) for k, v in vars(result.images).items()}
        arrays["held_names"] = np.array(held_names)
        if bundle is not None:
            arrays["category_names"] = np.array(list(bundle.categories), dtype=str)
            arrays["reason_names"] = np.array(list(bundle.risk_lut.reasons), dtype=str)
            arrays["reason_colours"] = np.array(bundle.risk_lut.colours(), np.uint8).reshape(-1, 3)
        np.savez_compressed(buf, **arrays)
        path = os.path.join(out_dir, "images.npz")
        write_atomic(path, buf.getvalue())
        paths.append(path)
    return paths


def recordings_csv(scores, held_names: tuple[str, ...]) -> str:
    """Recording scores as ``recording,frame,time_s,held,risk,valid`` rows.

    ``frame`` is the recording's own frame number; ``time_s`` is empty where the recording
    has no time stamps.
    """
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(["recording", "frame", "time_s", "held", "risk", "valid"])
    for name, numbers, stamps, values, valid in zip(
        scores.names,
        scores.numbers,
        scores.stamps,
        scores.frame_values,
        scores.frame_valid,
        strict=True,
    ):
        for j in range(len(numbers)):
            stamp = "" if not np.isfinite(stamps[j]) else f"{stamps[j]:.6f}"
            for k, held in enumerate(held_names):
                writer.writerow(
                    [name, int(numbers[j]), stamp, held, f"{values[j, k]:.6f}", int(valid[j, k])]
                )
    return out.getvalue()


def recordings_ranking(scores, held_names: tuple[str, ...]) -> dict:
    """Per held object (unique keys): recordings from safest to riskiest."""
    doc = {}
    for k, held in enumerate(held_names):
        doc[held] = [
            {
                "recording": scores.names[i],
                "risk": float(scores.trajectory_values[i, k]),
                "valid": bool(scores.trajectory_valid[i, k]),
                "frames": int(len(scores.numbers[i])),
            }
            for i in scores.ranking[:, k]
        ]
    return doc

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
    out_dir: str | os.PathLike, result: "ScoreResult", held_names: tuple[str, ...]
) -> list[str]:
    """Write ``values.csv`` and ``ranking.json`` (and ``images.npz`` if present) to ``out_dir``."""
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
        np.savez_compressed(buf, **{k: np.asarray(v) for k, v in vars(result.images).items()})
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

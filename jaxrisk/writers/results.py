"""Score results as files: ``values.csv``, ``ranking.json``, ``images.npz`` (atomic writes).

Reads any :class:`jaxrisk.ScoreResult`-like object; imports no JAX. No file ever holds a
NaN: a non-finite value (which the scorer does not produce) is written as the empty risk 1
with ``valid`` 0, and JSON is strict.
"""

import csv
import io
import json
import os
from typing import TYPE_CHECKING

import numpy as np

from jaxrisk.core.modes import EMPTY_RISK
from jaxrisk.writers.atomic import write_atomic

if TYPE_CHECKING:
    from jaxrisk.core.results import ScoreResult


def file_value(value, valid) -> tuple[float, bool]:
    """A value fit for a file: non-finite → (EMPTY_RISK, invalid)."""
    value = float(value)
    return (value, bool(valid)) if np.isfinite(value) else (EMPTY_RISK, False)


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
                risk, ok = file_value(values[i, j, k], valid[i, j, k])
                writer.writerow([i, j, held_names[k], f"{risk:.6f}", int(ok)])
    return out.getvalue()


def ranking_json(result: "ScoreResult", held_names: tuple[str, ...]) -> str:
    """Per held object: rollouts from safest to riskiest with their trajectory risk."""
    traj = np.asarray(result.trajectory_values)
    valid = np.asarray(result.trajectory_valid)
    order = np.asarray(result.ranking)
    doc = {}
    for k, name in enumerate(held_names):
        doc[name] = []
        for i in order[:, k]:
            risk, ok = file_value(traj[i, k], valid[i, k])
            doc[name].append({"rollout": int(i), "risk": risk, "valid": ok})
    return json.dumps(doc, indent=1, allow_nan=False)


def write_result(
    out_dir: str | os.PathLike,
    result: "ScoreResult",
    held_names: tuple[str, ...],
    bundle=None,
) -> list[str]:
    """Write ``values.csv`` and ``ranking.json`` (and ``images.npz`` if present) to ``out_dir``.

    Held names are made unique (``name``, ``name-2``, ...). ``images.npz`` holds the float
    and id arrays of :class:`jaxrisk.core.results.RiskImages` and, with ``bundle``, the
    id → name tables:
    ``category_names`` (ids 0…q−1; −1 unknown), ``reason_names`` (ids 0…; −1 no reason,
    −2 pair not rated, −3 unknown object), ``reason_colours`` and ``held_names``.
    """
    from jaxrisk.writers.names import unique_names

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
        arrays = {k: np.asarray(v) for k, v in vars(result.images).items() if v is not None}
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
                risk, ok = file_value(values[j, k], valid[j, k])
                writer.writerow([name, int(numbers[j]), stamp, held, f"{risk:.6f}", int(ok)])
    return out.getvalue()


def recordings_ranking(scores, held_names: tuple[str, ...]) -> dict:
    """Per held object (unique keys): recordings from safest to riskiest."""
    doc = {}
    for k, held in enumerate(held_names):
        doc[held] = []
        for i in scores.ranking[:, k]:
            risk, ok = file_value(scores.trajectory_values[i, k], scores.trajectory_valid[i, k])
            entry = dict(recording=scores.names[i], risk=risk, valid=ok)
            doc[held].append(dict(entry, frames=int(len(scores.numbers[i]))))
    return doc

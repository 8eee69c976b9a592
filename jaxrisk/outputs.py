"""Writing score results to files, atomically (temporary file + rename)."""

import contextlib
import csv
import io
import json
import os
import shutil
import tempfile
import uuid

import numpy as np

from jaxrisk.scorer import ScoreResult


def write_atomic(path: str | os.PathLike, data: bytes | str) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same directory and a rename."""
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=".tmp-", suffix=os.path.basename(path))
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data.encode() if isinstance(data, str) else data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_directory(path: str | os.PathLike):
    """Yield a temporary sibling directory; on success it replaces ``path`` by renames.

    On any error (or interruption) the temporary directory is removed and ``path`` is left
    as it was: a reader never sees a half-written directory under the final name.
    """
    path = os.path.abspath(os.fspath(path))
    tmp = f"{path}.partial-{uuid.uuid4().hex[:8]}"
    os.makedirs(tmp)
    try:
        yield tmp
        if os.path.exists(path):
            old = f"{path}.old-{uuid.uuid4().hex[:8]}"
            os.rename(path, old)
            os.rename(tmp, path)
            shutil.rmtree(old)
        else:
            os.rename(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def values_csv(result: ScoreResult, held_names: tuple[str, ...]) -> str:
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


def ranking_json(result: ScoreResult, held_names: tuple[str, ...]) -> str:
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
    out_dir: str | os.PathLike, result: ScoreResult, held_names: tuple[str, ...]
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

"""A bundle's memory of its training data: a small replay sample and held-out rows.

``replay.npz`` travels inside a trained bundle (sealed with its other files): rows of the
training pairs (``replay``: what adaptation mixes into every batch so the old pairs are
not forgotten) and of pairs the network never trained on (``held_out``: where adaptation
measures its drift). Features and targets are stored as float16 (unit features and
control values in [0, 1]: ~1e-3 precision), categories as names.
"""

import io
import os

import numpy as np

from jaxrisk.train.dataset import PAIR_FIELDS, PairSet

REPLAY_FILE = "replay.npz"
REPLAY_ROWS = 2048
HELD_OUT_ROWS = 1024


def sample_rows(pairs: PairSet, rows: int, seed: int) -> PairSet:
    """At most ``rows`` rows of ``pairs``, drawn without replacement."""
    if len(pairs) <= rows:
        return pairs
    pick = np.random.default_rng(seed).choice(len(pairs), size=rows, replace=False)
    return pairs.subset(np.sort(pick))


def pairs_arrays(pairs: PairSet, prefix: str) -> dict[str, np.ndarray]:
    """``pairs`` as named arrays (float16 features and targets) for an ``.npz``."""
    out = {}
    for f in PAIR_FIELDS:
        value = np.asarray(getattr(pairs, f))
        if f in ("held", "scene", "target"):
            value = value.astype(np.float16)
        elif f != "trajectory":
            value = value.astype(str)
        out[f"{prefix}/{f}"] = value
    return out


def pairs_from(arrays, prefix: str) -> PairSet | None:
    """The :class:`PairSet` stored under ``prefix`` (None when absent or empty)."""
    if f"{prefix}/target" not in arrays or len(arrays[f"{prefix}/target"]) == 0:
        return None
    values = {f: np.asarray(arrays[f"{prefix}/{f}"]) for f in PAIR_FIELDS}
    for f in ("held", "scene", "target"):
        values[f] = values[f].astype(np.float32)
    return PairSet(**values)


def replay_file(train: PairSet, held_out: PairSet | None, seed: int = 0) -> bytes:
    """The ``replay.npz`` content: :data:`REPLAY_ROWS` training rows and
    :data:`HELD_OUT_ROWS` held-out rows."""
    arrays = pairs_arrays(sample_rows(train, REPLAY_ROWS, seed), "replay")
    if held_out is not None and len(held_out):
        arrays |= pairs_arrays(sample_rows(held_out, HELD_OUT_ROWS, seed + 1), "held_out")
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    return buffer.getvalue()


def read_replay(bundle_path: str | os.PathLike) -> tuple[PairSet | None, PairSet | None]:
    """``(replay, held_out)`` rows of a bundle (None, None: the bundle has no replay file).

    Raises:
        ValueError: the file is not a replay file (naming it).
    """
    path = os.path.join(os.fspath(bundle_path), REPLAY_FILE)
    if not os.path.exists(path):
        return None, None
    try:
        with np.load(path, allow_pickle=False) as arrays:
            return pairs_from(arrays, "replay"), pairs_from(arrays, "held_out")
    except (OSError, ValueError, KeyError) as err:
        raise ValueError(f"{path}: not a jaxrisk replay file ({err})") from err

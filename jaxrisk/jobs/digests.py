"""Content hashes (SHA-256) of input files, output sets and in-memory models.

A dataset job records what it read and wrote with these, so that a rerun can tell a
finished recording (same input, outputs intact) from one to redo. Input fingerprints also
keep each file's size and modification time: when those are unchanged the stored hash is
trusted (as ``git`` does), so checking a finished recording does not read its video again.
"""

import hashlib
import os

import numpy as np

BLOCK = 1 << 20


def file_sha256(path: str) -> str:
    """The SHA-256 of one file's bytes, hex."""
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def _files(path: str) -> list[str]:
    """``path`` itself, or every file below the folder ``path`` (sorted, hidden included)."""
    if os.path.isfile(path):
        return [path]
    if not os.path.isdir(path):
        raise FileNotFoundError(f"no file or folder {path!r}")
    found = []
    for root, dirs, names in os.walk(path, followlinks=True):  # linked frame folders count
        dirs.sort()
        found += [os.path.join(root, n) for n in sorted(names)]
    return found


def _stats(paths: list[str]) -> list[list]:
    rows = []
    for top in paths:
        for f in _files(top):
            st = os.stat(f)
            rows.append([os.path.abspath(f), st.st_size, st.st_mtime_ns])
    return rows


def fingerprint(paths: list[str]) -> dict:
    """What identifies the inputs ``paths`` (files or folders): their files' sizes and
    modification times, and one SHA-256 over every file's name and bytes.

    Returns:
        ``{"files": [[path, size, mtime_ns], ...], "sha256": hex, "bytes": total}``.
    """
    stats = _stats(paths)
    h = hashlib.sha256()
    for f, size, _ in stats:
        h.update(f"{os.path.basename(f)}\0{size}\0".encode())
        with open(f, "rb") as fh:
            while block := fh.read(BLOCK):
                h.update(block)
    return dict(files=stats, sha256=h.hexdigest(), bytes=int(sum(s for _, s, _ in stats)))


def same_inputs(recorded: dict, paths: list[str]) -> bool:
    """Whether ``paths`` still hold what ``recorded`` (a :func:`fingerprint`) describes:
    by size and time alone where none changed, else by hashing them again."""
    try:
        stats = _stats(paths)
    except OSError:
        return False
    if stats == recorded.get("files"):
        return True
    if [(f, s) for f, s, _ in stats] != [(f, s) for f, s, _ in recorded.get("files", [])]:
        return False  # a file added, removed or resized: no need to read them
    return fingerprint(paths)["sha256"] == recorded.get("sha256")


def folder_hashes(folder: str) -> dict[str, str]:
    """SHA-256 of every file below ``folder``, keyed by its ``/``-separated relative path."""
    return {os.path.relpath(f, folder).replace(os.sep, "/"): file_sha256(f) for f in _files(folder)}


def intact(folder: str, hashes: dict[str, str]) -> str | None:
    """None if every file of ``hashes`` is in ``folder`` with that hash, else what differs."""
    for rel, expected in hashes.items():
        path = os.path.join(folder, *rel.split("/"))
        if not os.path.isfile(path):
            return f"{rel} is missing"
        if file_sha256(path) != expected:
            return f"{rel} has changed"
    return None


def tree_sha256(tree) -> str:
    """A SHA-256 over the array leaves of a pytree (dtype, shape and bytes of each), e.g. a
    model's parameters: equal hashes, equal numbers."""
    import jax

    h = hashlib.sha256()
    for leaf in jax.tree.leaves(tree):
        a = np.ascontiguousarray(np.asarray(leaf))
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()

"""Atomic writes, standard library only: every file jaxrisk writes goes through here.

A file is written to a temporary name in its directory, flushed to disk and renamed over
the final name, so a reader never sees a half-written file under that name; a directory
is built under a temporary sibling name and renamed into place when complete. Files get
the permissions ``open()`` would give (0666 less the user's umask), not the 0600 of a
temporary file.
"""

import contextlib
import glob
import json
import os
import shutil
import tempfile
import uuid


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_atomic(path: str | os.PathLike, data: bytes | str) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same directory and a rename.

    A temporary file a killed earlier write of ``path`` left behind is removed first.
    """
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    stale = os.path.join(
        glob.escape(directory), ".tmp-" + "?" * 8 + glob.escape(os.path.basename(path))
    )
    for left in glob.glob(stale):
        with contextlib.suppress(OSError):
            os.unlink(left)
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=".tmp-", suffix=os.path.basename(path))
    try:
        with os.fdopen(fd, "wb") as f:
            os.fchmod(f.fileno(), 0o666 & ~_umask())
            f.write(data.encode() if isinstance(data, str) else data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_json(path: str | os.PathLike, obj, *, indent: int = 1) -> None:
    """``obj`` as JSON, atomically (strict JSON: NaN and inf are refused)."""
    write_atomic(path, json.dumps(obj, indent=indent, allow_nan=False) + "\n")


def recover(path: str | os.PathLike) -> None:
    """Undo what a killed swap left beside ``path``: if ``path`` is missing but a
    ``path.old-*`` copy exists (killed between the two renames), the newest is put back;
    other ``.old-*`` and ``.partial-*`` siblings are stale and removed (one writer per path)."""
    path = os.path.abspath(os.fspath(path))
    olds = sorted(glob.glob(glob.escape(path) + ".old-*"), key=os.path.getmtime)
    if olds and not os.path.exists(path):
        os.rename(olds.pop(), path)
    for stale in olds + glob.glob(glob.escape(path) + ".partial-*"):
        shutil.rmtree(stale, ignore_errors=True)


def check_output_set(path: str | os.PathLike, marker: str, what: str, option: str = "--out"):
    """Refuse, before any work, an output set that could not replace ``path`` at the end.

    ``path`` must be new, empty, or an earlier ``what`` output (recognised by its ``marker``
    file), since the set replaces the directory whole; and its parent must take a new
    directory (tried for real: permissions, read-only file systems and full disks all show).

    Raises:
        ValueError: ``path`` is a file, or a directory of something else.
        PermissionError: ``path`` or its parent cannot be written.
    """
    path = os.path.abspath(os.fspath(path))
    if os.path.exists(path):
        if not os.path.isdir(path):
            raise ValueError(f"{option} {path!r} exists and is not a directory")
        if os.listdir(path) and not os.path.isfile(os.path.join(path, marker)):
            raise ValueError(
                f"{option} {path!r} is a non-empty directory that is not a jaxrisk {what} "
                "output; give a new or empty directory (the output set replaces it whole)"
            )
        if not os.access(path, os.W_OK | os.X_OK):
            raise PermissionError(f"{option} {path!r} is not writable")
    parent = os.path.dirname(path)
    try:
        os.makedirs(parent, exist_ok=True)
        os.rmdir(tempfile.mkdtemp(dir=parent, prefix=os.path.basename(path) + ".partial-"))
    except OSError as err:
        raise PermissionError(
            f"{option} {path!r}: cannot write in {parent!r} ({err.strerror or err})"
        ) from err


_IN_FLIGHT: set[str] = set()  # temporary directories of the output sets being built


def discard_in_flight() -> None:
    """Remove the temporary directories of every output set still being built (an
    interrupted process ending at once: the previous sets stay as they were)."""
    for tmp in list(_IN_FLIGHT):
        shutil.rmtree(tmp, ignore_errors=True)
        _IN_FLIGHT.discard(tmp)


@contextlib.contextmanager
def atomic_directory(path: str | os.PathLike):
    """Yield a temporary sibling directory; on success it replaces ``path`` by renames.

    On any error (or interruption) the temporary directory is removed and ``path`` is left
    as it was: a reader never sees a half-written directory under the final name, and the
    old copy is deleted only after the new one is in place. What a killed run left is
    cleaned first (:func:`recover`).
    """
    path = os.path.abspath(os.fspath(path))
    recover(path)
    tmp = f"{path}.partial-{uuid.uuid4().hex[:8]}"
    _IN_FLIGHT.add(tmp)
    try:
        os.makedirs(tmp)
        yield tmp
        _IN_FLIGHT.discard(tmp)  # complete: an exit from here on is finished by recover()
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
    finally:
        _IN_FLIGHT.discard(tmp)

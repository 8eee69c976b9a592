"""Atomic writes, standard library only: every file jaxrisk writes goes through here.

A file is written to a temporary name in its directory, flushed to disk and renamed over
the final name, so a reader never sees a half-written file under that name; a directory
(an *output set*: a score, a plan, a bundle, a map export, ...) is built under a temporary
sibling name and renamed into place when complete. Files get the permissions ``open()``
would give (0666 less the user's umask), not the 0600 of a temporary file.

The rules for what an output may replace, the same for every writer:

- a **symbolic link** is followed: the link stays as it is and the set (or file) replaces
  what it points to, under the same rules;
- an output **set** replaces only a missing path, an empty directory, or an earlier output
  of the same kind (recognised by its marker file); a regular file or a directory of
  something else is refused with an error before any work, and never renamed or deleted;
- one **writer** at a time: a set being built holds a lock (``.NAME.lock`` beside it, an
  advisory ``flock``), and a second process writing the same set ends with an error naming
  the first, its own work left alone.
"""

import contextlib
import dataclasses
import errno
import fcntl
import glob
import json
import math
import os
import re
import shutil
import tempfile
import uuid

import numpy as np


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_atomic(path: str | os.PathLike, data: bytes | str) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same directory and a rename.

    A symbolic link ``path`` is followed (its target is replaced, the link kept). A
    temporary file a killed earlier write of ``path`` left behind is removed first.

    Raises:
        IsADirectoryError: ``path`` is a directory.
    """
    path = os.path.realpath(os.fspath(path))
    if os.path.isdir(path):
        raise IsADirectoryError(f"{path!r} is a directory; expected a file to write")
    directory = os.path.dirname(path)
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


def json_number(x) -> float | None:
    """``x`` as a JSON number: ``float(x)``, or None (``null``) where it is not finite —
    strict JSON has no NaN or infinity, and a missing number must not read as a value."""
    x = float(x)
    return x if math.isfinite(x) else None


def json_ready(x):
    """``x`` ready for :func:`write_json`: dataclasses and tuples to lists, NumPy scalars
    and arrays to numbers and lists, keys to strings."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return json_ready(dataclasses.asdict(x))
    if isinstance(x, dict):
        return {str(k): json_ready(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [json_ready(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return json_ready(x.tolist())
    return x


def write_json(path: str | os.PathLike, obj, *, indent: int = 1) -> None:
    """``obj`` as JSON, atomically (strict JSON: NaN and inf are refused)."""
    write_atomic(path, json.dumps(obj, indent=indent, allow_nan=False) + "\n")


_SWAP_SUFFIX = re.compile(r"\.(old|partial)-[0-9a-f]{8}$")


def _swap_siblings(path: str, kind: str) -> list[str]:
    """``path.old-XXXXXXXX`` / ``path.partial-XXXXXXXX`` siblings this module made."""
    found = glob.glob(glob.escape(path) + f".{kind}-" + "?" * 8)
    return [p for p in found if _SWAP_SUFFIX.search(p[len(path) :])]


def recover(path: str | os.PathLike) -> None:
    """Undo what a killed swap left beside ``path``: if ``path`` is missing but a
    ``path.old-*`` copy exists (killed between the two renames), the newest is put back;
    other ``.old-*`` and ``.partial-*`` siblings (eight hex digits: only names this module
    makes) are stale and removed (one writer per path)."""
    path = os.path.abspath(os.fspath(path))
    olds = sorted(_swap_siblings(path, "old"), key=os.path.getmtime)
    if olds and not os.path.lexists(path):
        os.rename(olds.pop(), path)
    for stale in olds + _swap_siblings(path, "partial"):
        shutil.rmtree(stale, ignore_errors=True)


def output_target(path: str | os.PathLike) -> str:
    """The absolute path an output at ``path`` replaces: symbolic links followed."""
    return os.path.realpath(os.fspath(path))


def _named(path: str | os.PathLike, target: str) -> str:
    given = os.path.abspath(os.fspath(path))
    return repr(given) if given == target else f"{given!r} (a link to {target!r})"


def _check_replaceable(given, target: str, marker: str, what: str, option: str) -> None:
    if not os.path.lexists(target):
        return
    if not os.path.isdir(target):
        raise ValueError(
            f"{option} {_named(given, target)} exists and is not a directory; give a new or "
            f"empty directory, or an earlier jaxrisk {what} output"
        )
    if os.listdir(target) and not os.path.isfile(os.path.join(target, marker)):
        raise ValueError(
            f"{option} {_named(given, target)} is a non-empty directory that is not a "
            f"jaxrisk {what} output (no {marker}); give a new or empty directory (the "
            "output set replaces it whole)"
        )


def check_output_set(path: str | os.PathLike, marker: str, what: str, option: str = "--out"):
    """Refuse, before any work, an output set that could not replace ``path`` at the end.

    ``path`` (a symbolic link is followed) must be new, empty, or an earlier ``what``
    output (recognised by its ``marker`` file), since the set replaces the directory whole;
    and its parent must take a new directory (tried for real: permissions, read-only file
    systems and full disks all show).

    Raises:
        ValueError: ``path`` is a file, or a directory of something else.
        PermissionError: ``path`` or its parent cannot be written.
    """
    target = output_target(path)
    _check_replaceable(path, target, marker, what, option)
    if os.path.isdir(target) and not os.access(target, os.W_OK | os.X_OK):
        raise PermissionError(f"{option} {_named(path, target)} is not writable")
    parent = os.path.dirname(target)
    try:
        os.makedirs(parent, exist_ok=True)
        os.rmdir(tempfile.mkdtemp(dir=parent, prefix=os.path.basename(target) + ".partial-"))
    except OSError as err:
        raise PermissionError(
            f"{option} {_named(path, target)}: cannot write in {parent!r} ({err.strerror or err})"
        ) from err


_IN_FLIGHT: set[str] = set()  # temporary directories (and files) of outputs being built


def hold_in_flight(tmp: str) -> None:
    """Register the temporary file or folder ``tmp`` of an output still being built (e.g. a
    recording streamed to disk): an interrupted process ending at once removes it."""
    _IN_FLIGHT.add(os.fspath(tmp))


def release_in_flight(tmp: str) -> None:
    """``tmp`` is finished (renamed into place) or removed: no longer in flight."""
    _IN_FLIGHT.discard(os.fspath(tmp))


def discard_in_flight() -> None:
    """Remove the temporary directories (and files) of every output still being built (an
    interrupted process ending at once: the previous outputs stay as they were)."""
    for tmp in list(_IN_FLIGHT):
        if os.path.isdir(tmp) and not os.path.islink(tmp):
            shutil.rmtree(tmp, ignore_errors=True)
        elif os.path.lexists(tmp):
            with contextlib.suppress(OSError):
                os.remove(tmp)
        _IN_FLIGHT.discard(tmp)


class OutputBusyError(OSError):
    """Another process is writing the same output set."""


@contextlib.contextmanager
def writer_lock(target: str, option: str = "path"):
    """Hold the lock of the output set ``target`` (``.NAME.lock`` beside it) while the block
    runs; removed after.

    Raises:
        OutputBusyError: another process holds it (naming its process id).
    """
    lock = os.path.join(os.path.dirname(target), f".{os.path.basename(target)}.lock")
    os.makedirs(os.path.dirname(target), exist_ok=True)
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666 & ~_umask())
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
            os.close(fd)
            if err.errno not in (errno.EWOULDBLOCK, errno.EACCES):
                raise
            raise OutputBusyError(
                f"{option} {target!r} is being written by another process (pid {holder}); "
                "wait for it to finish, or give another output",
            ) from None
        try:
            same = os.fstat(fd).st_ino == os.stat(lock).st_ino  # not unlinked by a finisher
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)  # locked a file the last holder had already removed: take the new one
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        yield
    finally:
        with contextlib.suppress(OSError):
            os.unlink(lock)
        os.close(fd)


@contextlib.contextmanager
def atomic_directory(path: str | os.PathLike, *, marker: str, what: str, option: str = "path"):
    """Build an output set in a temporary sibling directory; on success it replaces ``path``.

    The one writer of every output set. ``path`` follows the module's rules (a link is
    followed; only a missing path, an empty directory or an earlier ``what`` output with
    its ``marker`` file is replaced — checked on entry and again just before the swap);
    the finished set must hold its ``marker``. On any error (or interruption) the
    temporary directory is removed and ``path`` is left as it was: a reader never sees a
    half-written directory under the final name, and the old copy is deleted only after
    the new one is in place. What a killed run left is cleaned first (:func:`recover`).

    Raises:
        ValueError: ``path`` is a file or a foreign directory (nothing is touched).
    """
    target = output_target(path)
    with writer_lock(target, option):
        recover(target)  # a killed run's leftovers (no live writer: the lock is ours)
        _check_replaceable(path, target, marker, what, option)
        with _built(path, target, marker, what, option) as tmp:
            yield tmp


@contextlib.contextmanager
def _built(path, target: str, marker: str, what: str, option: str):
    tmp = f"{target}.partial-{uuid.uuid4().hex[:8]}"
    _IN_FLIGHT.add(tmp)
    try:
        os.makedirs(tmp)
        yield tmp
        if not os.path.isfile(os.path.join(tmp, marker)):
            raise RuntimeError(f"the {what} output set was built without its {marker}")
        _check_replaceable(path, target, marker, what, option)  # changed while we worked?
        _IN_FLIGHT.discard(tmp)  # complete: an exit from here on is finished by recover()
        if os.path.lexists(target):
            old = f"{target}.old-{uuid.uuid4().hex[:8]}"
            os.rename(target, old)
            os.rename(tmp, target)
            shutil.rmtree(old)
        else:
            os.rename(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        _IN_FLIGHT.discard(tmp)

"""Recordings as users keep them: several paths, glob patterns and dataset roots.

:func:`expand_inputs` turns what a user gives (``--input`` repeated or with several
paths) into recordings, each with the name its outputs use:

- a recording of any kind (see :mod:`jaxrisk.readers.sources`) is itself, named by its
  file or folder;
- a glob pattern (``"recs/*.npz"``, quoted so that the shell leaves it) is every path it
  matches, sorted; a pattern that matches nothing is an error naming it;
- any other folder is a **dataset root**: every recording found below it (the original
  authors' tools take ``root/<scene>/<take>/rgb_png``), at most :data:`MAX_DEPTH` levels
  down, in sorted order, each named by its path below the root (``scene/take``; a file
  without its extension: ``scene/take.npz`` is ``scene/take``). A
  recording's own folders are not searched; hidden entries (``.name``) and files that are
  not recordings are skipped. A root with no recording is an error naming the rule; a
  recording up to three levels past the limit is named in a :class:`DatasetWarning`.

Patterns are expanded first (:func:`expand_patterns`), so a pattern's match is whatever it
names — a recording, a feature batch, a dataset root — as if it had been given itself.
"""

import glob
import os
import warnings

from jaxrisk.readers.sources import recording_kind

MAX_DEPTH = 3
_MAGIC = frozenset("*?[")


class DatasetWarning(UserWarning):
    """Something below a dataset root that looks like a recording was not taken."""


def _is_recording(path: str) -> bool:
    try:
        recording_kind(path)
    except (ValueError, OSError):
        return False
    return True


def find_recordings(root: str, max_depth: int = MAX_DEPTH) -> list[tuple[str, str]]:
    """``(name, path)`` of every recording below the folder ``root`` (module docstring)."""
    found: list[tuple[str, str]] = []
    deeper: list[str] = []

    def walk(folder: str, depth: int) -> None:
        try:
            entries = sorted(e for e in os.listdir(folder) if not e.startswith("."))
        except OSError as err:
            raise ValueError(f"{folder}: cannot list the folder ({err.strerror})") from err
        for entry in entries:
            path = os.path.join(folder, entry)
            if _is_recording(path):
                name = os.path.relpath(path, root).replace(os.sep, "/")
                if os.path.isfile(path):  # a file is named without its extension, as alone
                    name = os.path.splitext(name)[0]
                found.append((name, path))
            elif os.path.isdir(path) and depth < max_depth:
                walk(path, depth + 1)
            elif os.path.isdir(path):  # at the limit: say so if a recording is a little past it
                deeper.extend(_recordings_in(path, root))

    walk(root, 1)
    if deeper:
        more = f" and {len(deeper) - 3} more" if len(deeper) > 3 else ""
        warnings.warn(
            f"{root}: recordings more than {max_depth} folder levels below the root are not "
            f"taken: {', '.join(deeper[:3])}{more} — give their folder itself, or a pattern",
            DatasetWarning,
            stacklevel=2,
        )
    return found


def _recordings_in(folder: str, root: str, levels: int = 3, most: int = 4) -> list[str]:
    """Up to ``most`` recordings in ``folder`` or up to ``levels`` below it (links to
    folders not followed), by their path below ``root``."""
    try:
        entries = sorted(e for e in os.listdir(folder) if not e.startswith("."))
    except OSError:
        return []
    out: list[str] = []
    for entry in entries:
        path = os.path.join(folder, entry)
        if _is_recording(path):
            out.append(os.path.relpath(path, root).replace(os.sep, "/"))
        elif levels > 1 and os.path.isdir(path) and not os.path.islink(path):
            out += _recordings_in(path, root, levels - 1, most - len(out))
        if len(out) >= most:
            break
    return out


def expand_patterns(paths: list[str], option: str = "--input") -> list[str]:
    """``paths`` with every glob pattern (a path that does not exist and holds ``*``, ``?``
    or ``[``) replaced by its sorted matches.

    Raises:
        FileNotFoundError: a pattern that matches nothing.
    """
    out: list[str] = []
    for given in paths:
        if not os.path.exists(given) and _MAGIC & set(given):
            matches = sorted(glob.glob(given))
            if not matches:
                raise FileNotFoundError(f"{option} {given!r}: no file or folder matches")
            out += matches
        else:
            out.append(given)
    return out


def expand_inputs(paths: list[str], option: str = "--input") -> list[tuple[str | None, str]]:
    """``(name, path)`` of every recording ``paths`` give, in order (module docstring);
    ``name`` is None where the recording keeps its own.

    Raises:
        FileNotFoundError: a path that does not exist, or a pattern that matches nothing.
        ValueError: a folder that is neither a recording nor holds one.
    """
    out: list[tuple[str | None, str]] = []
    for given in expand_patterns(paths, option):
        if os.path.isdir(given) and not _is_recording(given):
            found = find_recordings(given)
            if not found:
                raise ValueError(
                    f"{option} {given!r} is neither a recording nor a dataset root: no "
                    f"recording in it or up to {MAX_DEPTH} folder levels below (e.g. the "
                    "authors' <root>/<scene>/<take>/rgb_png; kinds: jaxrisk score --help)"
                )
            out += found
        else:
            out.append((None, given))  # a recording, or a missing path the opener names
    return out

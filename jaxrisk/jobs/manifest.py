"""The manifest of a dataset job: which recordings, with what per-recording inputs.

One recording per line, in any kind ``jaxrisk score`` reads; ``#`` starts a comment; a
path with spaces is quoted as in a shell. After the path, ``key=value`` options that only
this recording needs::

    # recordings.txt
    lab/2026-11-03/scene_01
    lab/2026-11-03/scene_02      name=kitchen-b
    videos/clip 7.mp4            depth=videos/clip7_depth intrinsics=videos/k.json
    bags/run_3                   held_trajectory=bags/run_3_cup.csv

Relative paths are relative to the manifest's folder. Keys: ``name`` (the recording's
name in the outputs, at most 128 characters; default: its file name without extension —
shortened with a digest past 128 —, made unique by ``-2``, ``-3`` in manifest order),
``depth``, ``intrinsics``, ``held_trajectory``, ``held_masks``, ``fps``, ``depth_scale``.
"""

import os
import shlex
from dataclasses import dataclass, field

from jaxrisk.writers.names import MAX_NAME, file_name

KEYS = ("name", "depth", "intrinsics", "held_trajectory", "held_masks", "fps", "depth_scale")
PATH_KEYS = ("depth", "held_trajectory", "held_masks")  # and intrinsics when it is a file
NUMBER_KEYS = ("fps", "depth_scale")


@dataclass(frozen=True)
class ManifestEntry:
    """One recording of a job.

    Attributes:
        name: unique within the job, usable as a file name.
        path: the recording (absolute).
        options: per-recording inputs (``KEYS`` less ``name``); paths absolute, numbers float.
        line: the manifest line it came from (for messages).
    """

    name: str
    path: str
    options: dict = field(default_factory=dict)
    line: int = 0

    @property
    def inputs(self) -> list[str]:
        """Every file or folder this recording's scores depend on."""
        extra = [self.options[k] for k in PATH_KEYS if k in self.options]
        k = self.options.get("intrinsics")
        if isinstance(k, str) and os.path.exists(k):
            extra.append(k)
        return [self.path, *extra]


def _stem(path: str) -> str:
    base = os.path.basename(os.path.normpath(path))
    stem, ext = os.path.splitext(base)
    return stem if ext.lower() in {".npz", ".mp4", ".avi", ".mov", ".mkv", ".bag"} else base


def _option(where: str, key: str, value: str, root: str):
    if key in NUMBER_KEYS:
        try:
            number = float(value)
        except ValueError:
            number = float("nan")
        if not number > 0 or number == float("inf"):
            raise ValueError(f"{where}: {key} must be a positive number, got {value!r}")
        return number
    if key in PATH_KEYS:  # a missing one fails its recording alone, when it is opened
        return os.path.abspath(os.path.join(root, os.path.expanduser(value)))
    if key == "intrinsics":
        path = os.path.join(root, os.path.expanduser(value))
        return os.path.abspath(path) if os.path.exists(path) else value  # "fx,fy,cx,cy"
    return value


def parse_manifest(text: str, root: str, source: str = "manifest") -> list[ManifestEntry]:
    """Entries of a manifest's ``text`` (module docstring), paths relative to ``root``.

    Raises:
        ValueError: a line that does not parse, an unknown key, a name given twice, or no
            recordings at all.
    """
    rows = []
    for number, raw in enumerate(text.splitlines(), 1):
        where = f"{source} line {number}"
        try:
            words = shlex.split(raw, comments=True)
        except ValueError as err:
            raise ValueError(f"{where}: {err} in {raw.strip()!r}") from None
        if not words:
            continue
        path, options = os.path.abspath(os.path.join(root, os.path.expanduser(words[0]))), {}
        for word in words[1:]:
            key, eq, value = word.partition("=")
            if not eq or key not in KEYS or not value:
                raise ValueError(
                    f"{where}: expected key=value after the path with key one of "
                    f"{', '.join(KEYS)}; got {word!r}"
                )
            if key in options:
                raise ValueError(f"{where}: {key} given twice")
            options[key] = _option(where, key, value, root)
        rows.append((number, path, options))
    if not rows:
        raise ValueError(f"{source} lists no recordings")
    taken: dict[str, int] = {}
    for n, _, o in rows:
        if "name" not in o:
            continue
        if len(o["name"]) > MAX_NAME:
            raise ValueError(
                f"{source} line {n}: name {o['name'][:24]!r}… is {len(o['name'])} characters "
                f"long; a recording's name (its outputs' file names) is at most {MAX_NAME}"
            )
        if file_name(o["name"], "recording") != o["name"]:
            raise ValueError(
                f"{source} line {n}: name {o['name']!r} is not a portable file name "
                f"(letters, digits, '.', '_', '-'); e.g. {file_name(o['name'], 'recording')!r}"
            )
        if o["name"] in taken:
            raise ValueError(f"{source} lines {taken[o['name']]} and {n}: name {o['name']!r} twice")
        taken[o["name"]] = n
    entries = []
    for n, path, options in rows:
        name = options.pop("name", None)
        if name is None:
            base = name = file_name(_stem(path), "recording")
            k = 1
            while name in taken:
                k += 1
                name = f"{base}-{k}"
            taken[name] = n
        entries.append(ManifestEntry(name, path, options, n))
    return entries


def read_manifest(path: str) -> list[ManifestEntry]:
    """The entries of the manifest file ``path`` (module docstring)."""
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no manifest {path!r}")
    try:
        with open(path, encoding="utf-8-sig") as f:  # a byte-order mark is not a path
            text = f.read()
    except UnicodeDecodeError as err:
        raise ValueError(f"manifest {path!r} is not UTF-8 text ({err.reason})") from None
    return parse_manifest(text, os.path.dirname(os.path.abspath(path)), f"manifest {path!r}")


def share(entries: list, index: int, count: int) -> list:
    """Process ``index`` of ``count``'s recordings: every ``count``-th from ``index`` in
    manifest order (the same manifest and count always give the same shares)."""
    if count < 1 or not 0 <= index < count:
        raise ValueError(f"process {index} of {count}: need 0 ≤ process id < process count")
    return entries[index::count]

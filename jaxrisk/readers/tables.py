"""Text tables read strictly: one CSV reader for ratings, rules, attributes and trajectories,
one JSON reader for every metadata file.

UTF-8 with or without a byte-order mark (Excel's "CSV UTF-8"); the header must name the
required columns; a row with more or fewer fields than the header is an error naming its
line, never silently cut or padded.
"""

import csv
import functools
import json
import os


def _unique_keys(path: str, pairs: list) -> dict:
    """A JSON object whose keys are distinct (a repeated key is refused, not last-wins)."""
    out = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"{path}: key {key!r} appears twice in one JSON object")
        out[key] = value
    return out


def read_json(path: str | os.PathLike):
    """A UTF-8 JSON document (a byte-order mark is accepted).

    Raises:
        FileNotFoundError: no file.
        ValueError: a directory, not UTF-8 text, or not JSON (each naming the file).
    """
    path = os.fspath(path)
    if os.path.isdir(path):
        raise ValueError(f"{path}: is a directory, expected a JSON file")
    try:
        with open(path, encoding="utf-8-sig") as f:
            return json.load(f, object_pairs_hook=functools.partial(_unique_keys, path))
    except UnicodeDecodeError as err:
        raise ValueError(f"{path}: not UTF-8 text ({err.reason})") from err
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}: not valid JSON ({err})") from err


def read_rows(
    path: str | os.PathLike, required: tuple[str, ...], optional: tuple[str, ...] | None = None
) -> list[tuple[int, dict]]:
    """``(line number, row)`` pairs of a CSV file with a header; with ``optional``, the
    header may name only ``required`` and ``optional`` columns (a misspelt ``reasn`` would
    otherwise be dropped without a word).

    Raises:
        FileNotFoundError: no file.
        ValueError: not UTF-8 text, a directory, missing, unknown or repeated columns, or a
            row whose field count differs from the header's (each naming the file and line).
    """
    path = os.fspath(path)
    if os.path.isdir(path):
        raise ValueError(f"{path}: is a directory, expected a CSV file")
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            text = f.read()
    except UnicodeDecodeError as err:
        raise ValueError(f"{path}: not a UTF-8 text CSV file ({err.reason})") from err
    reader = csv.DictReader(text.splitlines())
    fields = reader.fieldnames or []
    twice = sorted({c for c in fields if fields.count(c) > 1})
    if twice:
        raise ValueError(f"{path}: the header names columns {twice} more than once")
    missing = [c for c in required if c not in fields]
    if missing:
        raise ValueError(f"{path}: missing columns {missing} (has {fields})")
    if optional is not None:
        known = (*required, *optional)
        if unknown := [c for c in fields if c not in known]:
            import difflib

            close = difflib.get_close_matches(unknown[0], known, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ValueError(
                f"{path}: unknown column {unknown[0]!r}{hint}; the columns are {list(known)}"
            )
    rows = []
    for row in reader:
        line = reader.line_num
        if None in row or any(v is None for v in row.values()):
            count = len(fields) + len(row.get(None) or ()) - sum(v is None for v in row.values())
            raise ValueError(
                f"{path}, row {line}: {count} fields where the header has {len(fields)}"
            )
        rows.append((line, row))
    return rows

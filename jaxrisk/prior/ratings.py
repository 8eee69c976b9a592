"""Ratings CSVs → a risk LUT: ``object_a, object_b, rating_1_unsafe_5_safe, reason`` rows,
jaxrisk's own files (``jaxrisk prior build``) and the original authors' (held object in
``object_b``, a pair rated more than once)."""

import os
from collections.abc import Sequence

import jax.numpy as jnp
import numpy as np

from jaxrisk.core.prior import MISSING_PAIR, NEUTRAL, NO_REASON, RiskLUT, category_index
from jaxrisk.readers.tables import read_rows

CSV_COLUMNS = ("object_a", "object_b", "rating_1_unsafe_5_safe", "reason")


def read_ratings(
    path: str | os.PathLike, held: str = "object_a"
) -> list[tuple[int, str, str, float, str | None]]:
    """``(line, held, scene, rating, reason)`` of every row of a ratings CSV.

    Raises:
        ValueError: naming the file and row: missing columns, a rating outside 1–5 or not
            a number, an empty name.
    """
    path = os.fspath(path)
    if held not in ("object_a", "object_b"):
        raise ValueError(f"held must be 'object_a' or 'object_b', got {held!r}")
    out = []
    for line, row in read_rows(path, CSV_COLUMNS):
        a, b = (row["object_a"] or "").strip(), (row["object_b"] or "").strip()
        if held == "object_b":
            a, b = b, a  # a: held, b: scene from here on
        if not a or not b:
            raise ValueError(f"{path}, row {line}: an object name is empty")
        try:
            rating = float(row["rating_1_unsafe_5_safe"])
        except (TypeError, ValueError):
            raise ValueError(
                f"{path}, row {line}: rating {row['rating_1_unsafe_5_safe']!r} is not a number"
            ) from None
        if not 1 <= rating <= 5:
            raise ValueError(f"{path}, row {line}: rating {rating} outside 1…5")
        out.append((line, a, b, rating, (row["reason"] or "").strip() or None))
    return out


DUPLICATES = ("error", "last", "mean", "first", "max")
AUTHORS_POLICIES = ("mean", "first", "max")  # the original PairLUT's conflict policies


def risk_lut_from_csv(
    path: str | os.PathLike,
    names: Sequence[str],
    *,
    symmetric: bool = True,
    duplicates: str | None = None,
    unknown: str = "error",
    held: str = "object_a",
) -> RiskLUT:
    """Read ``object_a, object_b, rating_1_unsafe_5_safe, reason`` rows into a risk LUT.

    Args:
        path: the CSV file.
        names: the category list (object LUT order); names match case-insensitively.
        symmetric: each row also rates (object_b, object_a) unless that pair has its own row
            (under ``error``/``last``; under the authors' policies both orders are one pair).
        duplicates: what a pair rated more than once gets. ``error`` (a second row for the
            same ordered pair with another rating or reason is refused, naming both rows;
            a repeat of the same rating and reason is harmless) or ``last`` (a later row
            wins) — or the original authors' PairLUT policies, for ratings from repeated
            language-model queries where a pair comes more than once and in both orders:
            every row rates its pair *and*, with ``symmetric``, the reverse order, into one
            table, where a pair already rated becomes ``mean`` (the value so far averaged
            with the new one, as the original does: for two ratings their mean, later
            ratings weighing more), ``first`` (kept) or ``max`` (the safer); the reason is
            the first non-empty one. None (default): ``mean`` for the authors' files
            (``held="object_b"``), else ``error``.
        unknown: ``error`` (default) or ``skip`` rows naming a category not in ``names``.
        held: the column naming the held object: ``object_a`` (jaxrisk's files) or
            ``object_b`` (the original authors' ratings CSV, where ``object_a`` is the scene
            object). With ``symmetric=False`` the wrong choice transposes every entry.

    Raises:
        ValueError: naming the file and row: missing columns, a rating outside 1–5 or not a
            number, an unknown name (with close matches), a duplicate under ``error``.
    """
    path = os.fspath(path)
    if held not in ("object_a", "object_b"):
        raise ValueError(f"held must be 'object_a' or 'object_b', got {held!r}")
    if duplicates is None:
        duplicates = "mean" if held == "object_b" else "error"
    if duplicates not in DUPLICATES or unknown not in ("error", "skip"):
        raise ValueError(
            f"duplicates must be one of {DUPLICATES} and unknown 'error'/'skip', "
            f"got {duplicates!r}, {unknown!r}"
        )
    if duplicates in AUTHORS_POLICIES:
        return _pooled_lut(path, names, symmetric, duplicates, unknown, held)
    rows, seen = [], {}
    for line, a, b, rating, why in read_ratings(path, held):
        try:
            key = (category_index(names, a), category_index(names, b))
        except ValueError as err:
            if unknown == "skip":
                continue
            raise ValueError(f"{path}, row {line}: {err}") from None
        if key in seen and duplicates == "error":
            first, before = seen[key]
            if before != (rating, why):
                raise ValueError(
                    f"{path}, row {line}: ({a!r}, {b!r}) already rated in row {first} "
                    f"({before[0]:g}, {before[1]!r}; here {rating:g}, {why!r}): keep one row, "
                    "or pass duplicates='last'"
                )
            continue
        seen[key] = (line, (rating, why))
        rows.append((a, b, rating, why))
    return RiskLUT.from_ratings(names, rows, symmetric=symmetric)


def _pooled_lut(path, names, symmetric: bool, policy: str, unknown: str, held: str) -> RiskLUT:
    """The original PairLUT's reading: every row into one table under ``policy``."""
    table: dict[tuple[int, int], tuple[float, str | None]] = {}

    def insert(key, p, why):
        if key not in table:
            table[key] = (p, why)
            return
        old, old_why = table[key]
        if policy == "mean":
            table[key] = ((old + p) / 2.0, old_why or why)
        elif policy == "max":
            table[key] = (max(old, p), old_why or why)

    for line, a, b, rating, why in read_ratings(path, held):
        try:
            i, j = category_index(names, a), category_index(names, b)
        except ValueError as err:
            if unknown == "skip":
                continue
            raise ValueError(f"{path}, row {line}: {err}") from None
        p = (rating - 1.0) / 4.0
        insert((i, j), p, why)
        if symmetric:
            insert((j, i), p, why)
    q = len(names)
    p_safe = np.full((q, q), NEUTRAL, np.float32)
    reason = np.full((q, q), MISSING_PAIR, np.int32)
    vocab = sorted({why for _, why in table.values() if why})
    for (i, j), (p, why) in table.items():
        p_safe[i, j] = p
        reason[i, j] = vocab.index(why) if why else NO_REASON
    return RiskLUT(jnp.asarray(p_safe), jnp.asarray(reason), tuple(names), tuple(vocab))

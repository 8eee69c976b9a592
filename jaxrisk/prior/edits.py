"""Rule files and a bundle's edit log: the prior edited in seconds, every change traceable.

A rule file is a CSV with the columns ``held, scene`` (patterns: a category name, a glob
such as ``*knife``, or ``@column>=n`` over the shipped category degrees) and any of
``rating, at_least, at_most, reason, both_orders`` (``1``/``yes``/``true``), e.g.::

    held,scene,rating,at_least,at_most,reason,both_orders
    knife,person,1,,,cut,
    @liquid>=2,@wet_damage>=3,,,2,spillage,yes
    *,table,,4,,,

A bundle keeps every edit in ``prior_edits.json`` (held, scene, rating and reason before →
after, the rule, its source, when), sealed with the bundle's other files; a swapped ratings
table (``jaxrisk prior set``) starts a new log.
"""

import datetime
import os
from collections.abc import Sequence

import numpy as np

from jaxrisk.core.bundle import ModelBundle
from jaxrisk.prior.rules import PriorEdit, PriorRule, apply_rules
from jaxrisk.readers.tables import read_json, read_rows

EDITS_FILE = "prior_edits.json"
EDITS_FORMAT = "jaxrisk.prior_edits/1"
_YES, _NO = ("1", "yes", "true", "y"), ("", "0", "no", "false", "n")
RULE_COLUMNS = ("rating", "at_least", "at_most", "reason", "both_orders")  # besides held, scene


def _rule_number(path: str, line: int, row: dict, column: str) -> float | None:
    text = (row.get(column) or "").strip()
    if not text:
        return None
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"{path}, row {line}: {column} {text!r} is not a number") from None


def read_rules(path: str | os.PathLike) -> list[PriorRule]:
    """The rules of a rule file, in order, each knowing its ``file:line``.

    Raises:
        FileNotFoundError: no file.
        ValueError: a malformed row (naming the file, the line and the column), or no rule.
    """
    path = os.fspath(path)
    rules = []
    for line, row in read_rows(path, ("held", "scene"), RULE_COLUMNS):
        if (row["held"] or "").lstrip().startswith("#"):
            continue
        both = (row.get("both_orders") or "").strip().lower()
        if both not in _YES + _NO:
            raise ValueError(f"{path}, row {line}: both_orders {both!r}: expected yes or no")
        try:
            rules.append(
                PriorRule(
                    (row["held"] or "").strip(),
                    (row["scene"] or "").strip(),
                    rating=_rule_number(path, line, row, "rating"),
                    at_least=_rule_number(path, line, row, "at_least"),
                    at_most=_rule_number(path, line, row, "at_most"),
                    reason=(row.get("reason") or "").strip() or None,
                    both_orders=both in _YES,
                    source=f"{os.path.basename(path)}:{line}",
                )
            )
        except ValueError as err:
            text = str(err)
            text = text.split("): ", 1)[1] if text.startswith("rule (") else text
            raise ValueError(f"{path}, row {line}: {text}") from None
    if not rules:
        raise ValueError(f"{path}: no rule (expected rows under a header held,scene,rating,…)")
    return rules


def category_degrees(names: Sequence[str]) -> dict[str, np.ndarray]:
    """Column → ``[q]`` degrees of ``names`` from the shipped tables, for ``@`` selectors.

    The graded table's columns (0–3: ``liquid``, ``wet_damage``, ``mains``, ``sharp``, …)
    and the attribute table's others (0/1: ``electronic``, ``soft``); a category neither
    table lists has degree 0 everywhere.
    """
    from jaxrisk.prior.attributes import load_attributes
    from jaxrisk.prior.grades import load_grades

    degrees: dict[str, np.ndarray] = {}
    for table, columns, values in (
        (g := load_grades(), g.columns, g.values),
        (a := load_attributes(), a.attributes, a.values),
    ):
        index = {n.lower(): i for i, n in enumerate(table.names)}
        rows = [index.get(n.lower()) for n in names]
        for c, column in enumerate(columns):
            if column not in degrees:
                degrees[column] = np.asarray(
                    [0 if r is None else int(values[r, c]) for r in rows], np.int32
                )
    return degrees


def read_edits(path: str | os.PathLike) -> list[dict]:
    """The edit log of the bundle at ``path`` (empty when its prior was never edited)."""
    log = os.path.join(os.fspath(path), EDITS_FILE)
    if not os.path.exists(log):
        return []
    doc = read_json(log)
    if not isinstance(doc, dict) or doc.get("format") != EDITS_FORMAT:
        raise ValueError(f"{log}: not a jaxrisk prior-edit log ({EDITS_FORMAT})")
    edits = doc.get("edits")
    if not isinstance(edits, list) or not all(isinstance(e, dict) for e in edits):
        raise ValueError(f"{log}: 'edits' must be a list of objects")
    return edits


def edit_log(edits: Sequence[dict]) -> dict:
    """The JSON document of an edit log."""
    return {"format": EDITS_FORMAT, "edits": list(edits)}


def edit_bundle(
    bundle: ModelBundle, rules: Sequence[PriorRule], log: Sequence[dict] = ()
) -> tuple[ModelBundle, tuple[PriorEdit, ...], list[dict]]:
    """Apply ``rules`` to ``bundle``'s risk LUT; the likelihood and object LUT are kept.

    Returns:
        ``(edited bundle, the edits, log)``: ``log`` extended by the edits, each stamped
        with the UTC time.
    """
    lut, edits = apply_rules(bundle.risk_lut, rules, category_degrees(bundle.categories))
    edited = bundle.with_risk_lut(lut)
    when = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    return edited, edits, [*log, *({**e.to_dict(), "applied": when} for e in edits)]


def latest_edits(log: Sequence[dict]) -> dict[tuple[str, str], dict]:
    """(held, scene) lower-cased → the last edit of that pair."""
    return {(e["held"].lower(), e["scene"].lower()): e for e in log}

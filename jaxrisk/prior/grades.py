"""The graded offline prior: hazard degrees per category + readable rules → a risk LUT.

Two editable data files, each row explaining itself:

- ``data/category_grades.csv``: one row per category (all 338 reviewed), degrees 0–3 where
  the consequence differs — ``liquid`` carried (3: an open cup), ``wet_damage`` to the
  scene object (1: a sealed appliance such as a fridge, 2: vented or absorbent — a
  microwave, a book — 3: open electronics, mains or upholstery — a laptop, a power strip,
  a sofa), ``mains`` (exposed sockets and cords), ``value``, ``fragile``, ``sharp``,
  ``hot``, ``flammable``, ``heavy``, ``chemical``, ``cuttable``, and ``support`` (0/1);
- ``data/risk_grades.csv``: rules ``when, rating_1_unsafe_5_safe, reason, why`` where
  ``when`` is conditions joined by ``&`` such as ``held.liquid>=3 & scene.wet_damage>=3``.

Rating of an ordered pair (held A, scene B): a support surface on the scene side is 5
(the tabletop ruleset); otherwise the lowest rating of the rules matching (A, B) or
(B, A) — moving A near B is as dangerous as knocking B with A — the earliest such rule
naming the reason (:func:`explain` says which); no rule: 5.
"""

import operator
import os
import re
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from jaxrisk.core.prior import RiskLUT, category_index
from jaxrisk.readers.tables import read_rows
from jaxrisk.storage.shipped import data_path

_OPS = {">=": operator.ge, "<=": operator.le, "==": operator.eq, ">": operator.gt, "<": operator.lt}
_TERM = re.compile(r"^(held|scene)\.(\w+)\s*(>=|<=|==|>|<)\s*(\d+)$")


@dataclass(frozen=True)
class CategoryGrades:
    """``values[q, a]`` hazard degrees (0–3) of q categories."""

    names: tuple[str, ...]
    columns: tuple[str, ...]
    values: np.ndarray

    def of(self, name: str) -> dict[str, int]:
        row = self.values[category_index(self.names, name)]
        return dict(zip(self.columns, (int(v) for v in row), strict=True))


@dataclass(frozen=True)
class GradedRule:
    """One rule: every ``(side, column, op, level)`` term holds → at most ``rating``."""

    terms: tuple[tuple[str, str, str, int], ...]
    rating: float
    reason: str | None
    why: str
    text: str


def load_grades(path: str | os.PathLike | None = None) -> CategoryGrades:
    """Read a category-grades CSV (default: the shipped one)."""
    path = os.fspath(path) if path is not None else data_path("category_grades.csv")
    rows = read_rows(path, ("category", "support"))
    columns = tuple(c for c in rows[0][1] if c != "category") if rows else ()
    names, values, seen = [], [], {}
    for line, row in rows:
        name = " ".join((row["category"] or "").split())
        if not name or name.lower() in seen:
            why = "an empty name" if not name else f"already listed in row {seen[name.lower()]}"
            raise ValueError(f"{path}, row {line}: category {name!r}: {why}")
        seen[name.lower()] = line
        try:
            levels = [int(row[c]) for c in columns]
        except (TypeError, ValueError):
            raise ValueError(f"{path}, row {line} ({name!r}): degrees must be integers") from None
        if not all(0 <= v <= 3 for v in levels) or row["support"] not in ("0", "1"):
            raise ValueError(f"{path}, row {line} ({name!r}): degrees 0–3, support 0 or 1")
        names.append(name)
        values.append(levels)
    if not names:
        raise ValueError(f"{path}: no categories")
    return CategoryGrades(tuple(names), columns, np.asarray(values, np.int32))


def load_graded_rules(
    path: str | os.PathLike | None = None, columns: tuple[str, ...] = ()
) -> list[GradedRule]:
    """Read a graded-rules CSV (default: the shipped one); columns checked when given."""
    path = os.fspath(path) if path is not None else data_path("risk_grades.csv")
    rules, seen = [], {}
    for line, row in read_rows(path, ("when", "rating_1_unsafe_5_safe", "reason", "why")):
        text = " ".join((row["when"] or "").split())
        if text in seen:
            raise ValueError(
                f"{path}, row {line}: the condition {text!r} is already given in row "
                f"{seen[text]}; give each condition once"
            )
        seen[text] = line
        terms = []
        for part in text.split("&"):
            match = _TERM.match(part.strip())
            if match is None:
                raise ValueError(
                    f"{path}, row {line}: {part.strip()!r} is not a condition like "
                    "held.liquid>=3 or scene.wet_damage>=2"
                )
            side, column, op, level = match.groups()
            if columns and column not in columns:
                raise ValueError(
                    f"{path}, row {line}: unknown column {column!r} (known: {list(columns)})"
                )
            terms.append((side, column, op, int(level)))
        try:
            rating = float(row["rating_1_unsafe_5_safe"])
        except (TypeError, ValueError):
            raise ValueError(f"{path}, row {line}: the rating is not a number") from None
        if not 1 <= rating <= 5:
            raise ValueError(f"{path}, row {line}: rating {rating} outside 1…5")
        reason = (row["reason"] or "").strip() or None
        rules.append(GradedRule(tuple(terms), rating, reason, (row["why"] or "").strip(), text))
    return rules


def _side_mask(grades: CategoryGrades, rule: GradedRule, side: str) -> np.ndarray:
    mask = np.ones(len(grades.names), bool)
    for s, column, op, level in rule.terms:
        if s == side:
            mask &= _OPS[op](grades.values[:, grades.columns.index(column)], level)
    return mask


def rule_tables(grades: CategoryGrades, rules: list[GradedRule]):
    """``(rating [q, q], rule index [q, q] (−1: none or support))``."""
    q = len(grades.names)
    rating = np.full((q, q), 5.0)
    which = np.full((q, q), -1, np.int64)
    order = sorted(range(len(rules)), key=lambda k: (-rules[k].rating, -k))  # best last
    for k in order:
        hit = np.outer(_side_mask(grades, rules[k], "held"), _side_mask(grades, rules[k], "scene"))
        hit = hit | hit.T  # (A, B) or (B, A)
        better = hit & (rules[k].rating <= rating)
        rating[better], which[better] = rules[k].rating, k
    support = grades.values[:, grades.columns.index("support")].astype(bool)
    rating[:, support], which[:, support] = 5.0, -1
    return rating, which


def graded_risk_lut(
    grades: CategoryGrades | None = None, rules: list[GradedRule] | None = None
) -> RiskLUT:
    """The graded rule-based risk LUT over every pair of categories (module docstring)."""
    grades = grades or load_grades()
    rules = rules if rules is not None else load_graded_rules(columns=grades.columns)
    for rule in rules:
        unknown = [c for _, c, _, _ in rule.terms if c not in grades.columns]
        if unknown:
            raise ValueError(f"rule {rule.text!r}: unknown column {unknown[0]!r}")
    rating, which = rule_tables(grades, rules)
    reasons = sorted({r.reason for r in rules if r.reason})
    ids = np.array([reasons.index(r.reason) if r.reason else -1 for r in rules] + [-1])
    reason = ids[which].astype(np.int32)  # which = −1 picks the trailing −1
    p_safe = ((rating - 1.0) / 4.0).astype(np.float32)
    return RiskLUT(jnp.asarray(p_safe), jnp.asarray(reason), grades.names, tuple(reasons))


def explain(
    held: str,
    scene: str,
    grades: CategoryGrades | None = None,
    rules: list[GradedRule] | None = None,
    tables: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[float, str | None, str]:
    """``(rating, reason, why)`` of one pair: the rule that decided it, in words.

    ``tables``: :func:`rule_tables` of ``grades`` and ``rules``, to explain many pairs
    without recomputing them.
    """
    grades = grades or load_grades()
    rules = rules if rules is not None else load_graded_rules(columns=grades.columns)
    i, j = category_index(grades.names, held), category_index(grades.names, scene)
    rating, which = tables if tables is not None else rule_tables(grades, rules)
    k = int(which[i, j])
    if k < 0:
        support = grades.values[j, grades.columns.index("support")]
        return 5.0, None, ("a support surface (tabletop ruleset)" if support else "no rule applies")
    rule = rules[k]
    return float(rating[i, j]), rule.reason, f"{rule.why} [{rule.text}]"

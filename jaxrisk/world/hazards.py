"""The offline common-sense prior: category hazard attributes + a rule table → risk LUT.

Two data files ship with the package and can be edited or replaced without touching code:

- ``data/category_attributes.csv``: one row per category, 0/1 columns for hazard
  attributes (liquid, chemical, electronic, sharp, hot, flammable, fragile, heavy, soft,
  support);
- ``data/risk_rules.csv``: rows ``held_attribute, scene_attribute, rating_1_unsafe_5_safe,
  reason`` (``*`` matches any held object).

Rating of an ordered pair (held A, scene B):

1. B is a support surface (``support``): the ``*,support`` rule (safe: 5). Objects are
   meant to be put down on tables, desks and counters.
2. Otherwise the lowest rating of every rule matching (A, B) *or* (B, A): moving A near B
   is as dangerous as knocking B with A, so the table is symmetric except for pairs with a
   support surface on the scene side. No matching rule: 5, no reason.
"""

import os
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from jaxrisk.core.prior import RiskLUT, category_index
from jaxrisk.io.tables import read_rows
from jaxrisk.world.shipped import data_path

SAFE = 5.0


def _read_csv(path: str, required: tuple[str, ...]) -> list[dict]:
    return [row for _, row in read_rows(path, required)]


@dataclass(frozen=True)
class CategoryAttributes:
    """``values[q, a]`` 0/1 hazard attributes of q categories."""

    names: tuple[str, ...]
    attributes: tuple[str, ...]
    values: np.ndarray

    def of(self, name: str) -> set[str]:
        row = self.values[category_index(self.names, name)]
        return {a for a, v in zip(self.attributes, row, strict=True) if v}


def load_attributes(path: str | os.PathLike | None = None) -> CategoryAttributes:
    """Read a category-attribute CSV (default: the shipped one)."""
    path = os.fspath(path) if path is not None else data_path("category_attributes.csv")
    rows = _read_csv(path, ("category",))
    if not rows:
        raise ValueError(f"{path}: no categories")
    attributes = tuple(c for c in rows[0] if c != "category")
    names, values = [], []
    for i, row in enumerate(rows, start=2):
        try:
            values.append([int(row[a]) for a in attributes])
        except (TypeError, ValueError) as err:
            raise ValueError(
                f"{path}, row {i} ({row.get('category')!r}): attributes must be 0/1"
            ) from err
        names.append(row["category"].strip())
    seen: dict[str, int] = {}
    for i, name in enumerate(names, start=2):
        if name.lower() in seen:
            raise ValueError(
                f"{path}, row {i}: category {name!r} already listed in row {seen[name.lower()]}"
            )
        seen[name.lower()] = i
    values = np.array(values, np.int8)
    if not np.isin(values, (0, 1)).all():
        raise ValueError(f"{path}: attribute values must be 0 or 1")
    return CategoryAttributes(tuple(names), attributes, values)


@dataclass(frozen=True)
class Rule:
    held: str  # attribute or "*"
    scene: str
    rating: float
    reason: str | None


def load_rules(
    path: str | os.PathLike | None = None, attributes: tuple[str, ...] = ()
) -> list[Rule]:
    """Read a rule CSV (default: the shipped one); attributes are checked when given."""
    path = os.fspath(path) if path is not None else data_path("risk_rules.csv")
    cols = ("held_attribute", "scene_attribute", "rating_1_unsafe_5_safe", "reason")
    rules, seen = [], {}
    for i, row in enumerate(_read_csv(path, cols), start=2):
        try:
            rating = float(row["rating_1_unsafe_5_safe"])
        except ValueError as err:
            raise ValueError(
                f"{path}, row {i}: rating {row['rating_1_unsafe_5_safe']!r} is not a number"
            ) from err
        if not 1 <= rating <= 5:
            raise ValueError(f"{path}, row {i}: rating {rating} outside 1…5")
        held, scene = row["held_attribute"].strip(), row["scene_attribute"].strip()
        for a in (held, scene):
            if attributes and a != "*" and a not in attributes:
                raise ValueError(
                    f"{path}, row {i}: unknown attribute {a!r} (known: {list(attributes)})"
                )
        if (held, scene) in seen:
            raise ValueError(
                f"{path}, row {i}: the rule ({held!r}, {scene!r}) is already given in row "
                f"{seen[held, scene]}; give each attribute pair once"
            )
        seen[held, scene] = i
        rules.append(Rule(held, scene, rating, row["reason"].strip() or None))
    return rules


def offline_risk_lut(
    attributes: CategoryAttributes | None = None, rules: list[Rule] | None = None
) -> RiskLUT:
    """The rule-based risk LUT over every pair of categories (see module docstring)."""
    attributes = attributes or load_attributes()
    rules = rules if rules is not None else load_rules(attributes=attributes.attributes)
    q = len(attributes.names)
    has = {a: attributes.values[:, j].astype(bool) for j, a in enumerate(attributes.attributes)}
    for r in rules:
        unknown = [a for a in (r.held, r.scene) if a not in has and a not in ("*", "support")]
        if unknown:
            raise ValueError(
                f"rule {r}: unknown attribute {unknown[0]!r} (known: {list(attributes.attributes)})"
            )
    everything = np.ones(q, bool)
    reasons = sorted({r.reason for r in rules if r.reason})
    rating = np.full((q, q), SAFE)
    reason = np.full((q, q), -1, np.int32)
    directional = [r for r in rules if r.scene != "support"]
    for r in sorted(directional, key=lambda r: -r.rating):  # lowest rating written last
        held = everything if r.held == "*" else has[r.held]
        scene = everything if r.scene == "*" else has[r.scene]
        hit = np.outer(held, scene)
        hit = hit | hit.T  # (A, B) or (B, A)
        better = hit & (r.rating <= rating)
        rating[better] = r.rating
        reason[better] = reasons.index(r.reason) if r.reason else -1
    if "support" in has:
        support_rules = [r for r in rules if r.scene == "support"]
        safe = min((r.rating for r in support_rules), default=SAFE)
        why = next((r.reason for r in support_rules if r.reason), None)
        rating[:, has["support"]] = safe
        reason[:, has["support"]] = reasons.index(why) if why else -1
    p_safe = ((rating - 1.0) / 4.0).astype(np.float32)
    return RiskLUT(jnp.asarray(p_safe), jnp.asarray(reason), attributes.names, tuple(reasons))

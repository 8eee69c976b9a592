"""Common-sense rules applied to a risk LUT in place of retraining: the prior's fast edit.

A :class:`PriorRule` names the held objects and the scene objects it covers by a
*pattern* and bounds their rating (1 unsafe … 5 safe):

- a category name (``knife``; case-insensitive, an unknown name lists close matches);
- a glob over the names (``*knife``, ``*``: every category);
- an attribute selector ``@column`` or ``@column>=n`` (``<=``, ``==``, ``>``, ``<``) over a
  table of per-category degrees (``@liquid>=2``, ``@electronic``: degree ≥ 1).

``rating`` sets the pair's rating; ``at_most``/``at_least`` only move ratings outside the
bound onto it (a pair never rated counts as 3, P(safe) 0.5, as scoring reads it). Every
pair a rule changes is returned as a :class:`PriorEdit` — the provenance a bundle keeps.
Only the LUT's leaves change, unless a rule brings a new reason (the vocabulary is
static): a compiled scorer scores the edited bundle without recompiling.
"""

import fnmatch
import math
import operator
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import jax
import jax.numpy as jnp
import numpy as np

from jaxrisk.core.prior import MISSING_PAIR, NO_REASON, RiskLUT, category_index

_OPS = {">=": operator.ge, "<=": operator.le, "==": operator.eq, ">": operator.gt, "<": operator.lt}
_SELECTOR = re.compile(r"^@(\w+)\s*(?:(>=|<=|==|>|<)\s*(\d+))?$")


@dataclass(frozen=True)
class PriorRule:
    """Bounds on the rating of every (held, scene) pair the two patterns cover.

    Attributes:
        held: pattern of the held objects (see the module docstring).
        scene: pattern of the scene objects.
        rating: the rating to set (1…5), or None.
        at_least: lower bound (1…5), or None.
        at_most: upper bound (1…5), or None.
        reason: hazard reason given to the pairs the rule changes (None: keep theirs).
        both_orders: also apply to (scene, held).
        source: where the rule comes from (``rules.csv:4``, ``command line``).
    """

    held: str
    scene: str
    rating: float | None = None
    at_least: float | None = None
    at_most: float | None = None
    reason: str | None = None
    both_orders: bool = False
    source: str = "python"

    def __post_init__(self):
        where = f"rule ({self.source})"
        for name in ("held", "scene"):
            value = getattr(self, name)
            if not isinstance(value, str) or not value.strip():
                raise ValueError(f"{where}: {name} must be a non-empty pattern, got {value!r}")
        for name in ("rating", "at_least", "at_most"):
            value = getattr(self, name)
            if value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"{where}: {name} must be a number in 1…5, got {value!r}")
            if not (math.isfinite(value) and 1 <= value <= 5):
                raise ValueError(f"{where}: {name} must lie in 1…5, got {value!r}")
        bounds = (self.at_least, self.at_most)
        if self.rating is None and bounds == (None, None):
            raise ValueError(f"{where}: give a rating, at_least or at_most")
        if self.rating is not None and bounds != (None, None):
            raise ValueError(f"{where}: give either a rating or bounds (at_least/at_most)")
        if None not in bounds and self.at_least > self.at_most:
            raise ValueError(f"{where}: at_least {self.at_least} > at_most {self.at_most}")
        if self.reason is not None and not (isinstance(self.reason, str) and self.reason.strip()):
            raise ValueError(f"{where}: reason must be a non-empty string or None")

    @property
    def text(self) -> str:
        """The rule as one readable line."""
        if self.rating is not None:
            bound = f"= {self.rating:g}"
        else:
            parts = [f"≥ {self.at_least:g}"] if self.at_least is not None else []
            parts += [f"≤ {self.at_most:g}"] if self.at_most is not None else []
            bound = " and ".join(parts)
        link = "↔" if self.both_orders else "near"
        why = f" ({self.reason})" if self.reason else ""
        return f"held {self.held} {link} {self.scene}: rating {bound}{why}"

    def target(self, rating: float) -> float:
        """The rating this rule gives a pair rated ``rating``."""
        if self.rating is not None:
            return float(self.rating)
        lo = -math.inf if self.at_least is None else self.at_least
        hi = math.inf if self.at_most is None else self.at_most
        return float(min(max(rating, lo), hi))


@dataclass(frozen=True)
class PriorEdit:
    """One pair a rule changed: ratings (None: never rated) and reasons before → after."""

    held: str
    scene: str
    before: float | None
    after: float
    reason_before: str | None
    reason_after: str | None
    rule: str
    source: str

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def match(pattern: str, names: Sequence[str], degrees: Mapping[str, np.ndarray] | None = None):
    """Ids of the categories ``pattern`` covers (a name, a glob or ``@column>=n``).

    Args:
        pattern: the pattern.
        names: the q category names.
        degrees: column → ``[q]`` int degrees, for ``@`` selectors.

    Raises:
        ValueError: an unknown name (with close matches) or column, a malformed selector,
            or a glob that covers no category.
    """
    pattern = " ".join(pattern.split())
    if pattern.startswith("@"):
        found = _SELECTOR.match(pattern)
        if not found:
            raise ValueError(f"selector {pattern!r}: expected @column or @column>=n")
        column, op, level = found.groups()
        if not degrees or column not in degrees:
            known = sorted(degrees or ())
            raise ValueError(f"selector {pattern!r}: no column {column!r}; columns: {known}")
        ok = _OPS[op or ">="](np.asarray(degrees[column]), int(level or 1))
        return np.flatnonzero(ok)
    if any(c in pattern for c in "*?["):
        ids = [i for i, n in enumerate(names) if fnmatch.fnmatch(n.lower(), pattern.lower())]
        if not ids:
            raise ValueError(f"pattern {pattern!r} covers no category")
        return np.asarray(ids)
    return np.asarray([category_index(names, pattern)])


def apply_rules(
    lut: RiskLUT,
    rules: Sequence[PriorRule],
    degrees: Mapping[str, np.ndarray] | None = None,
) -> tuple[RiskLUT, tuple[PriorEdit, ...]]:
    """Apply ``rules`` in order (a later rule sees the earlier ones' edits).

    Args:
        lut: the risk LUT to edit (not modified).
        rules: the rules.
        degrees: column → ``[q]`` per-category degrees for ``@`` selectors, in the LUT's
            category order.

    Returns:
        ``(edited LUT, the pairs that changed)``; a rule that changes nothing is no edit.

    Raises:
        ValueError: a pattern names nothing (the error names the rule's source), or a
            selector covers no pair of this LUT.
    """
    p = np.array(lut.p_safe, np.float64)
    reason = np.array(lut.reason, np.int32)
    vocab = list(lut.reasons)
    edits = []

    def name_of(rid: int) -> str | None:
        return vocab[rid] if rid >= 0 else None

    for rule in rules:
        try:
            held, scene = (
                match(rule.held, lut.names, degrees),
                match(rule.scene, lut.names, degrees),
            )
        except ValueError as err:
            raise ValueError(f"rule ({rule.source}) {rule.text!r}: {err}") from None
        pairs = [(i, j) for i in held for j in scene]
        if rule.both_orders:
            given = set(pairs)
            pairs += [(j, i) for i, j in pairs if (j, i) not in given]
        if not pairs:
            raise ValueError(f"rule ({rule.source}) {rule.text!r} covers no pair of this LUT")
        rid = None
        if rule.reason is not None:
            if rule.reason not in vocab:
                vocab.append(rule.reason)
            rid = vocab.index(rule.reason)
        for i, j in pairs:
            rated = reason[i, j] != MISSING_PAIR
            before = 1.0 + 4.0 * p[i, j]
            after = rule.target(before)
            if rule.rating is None and after == before:
                continue  # the bound holds already: the pair (and its reason) stay
            new_rid = rid if rid is not None else (reason[i, j] if rated else NO_REASON)
            if rated and after == before and new_rid == reason[i, j]:
                continue
            edits.append(
                PriorEdit(
                    lut.names[i],
                    lut.names[j],
                    round(before, 6) if rated else None,
                    after,
                    name_of(int(reason[i, j])),
                    name_of(int(new_rid)),
                    rule.text,
                    rule.source,
                )
            )
            p[i, j], reason[i, j] = (after - 1.0) / 4.0, new_rid
    palette = lut.palette
    if palette and len(vocab) > len(lut.reasons):  # keep the own colours, add new ones
        extra = replace(lut, reasons=tuple(vocab), palette=()).colours()[len(palette) :]
        palette = (*palette, *extra)
    edited = RiskLUT(
        _placed_like(p.astype(np.float32), lut.p_safe),
        _placed_like(reason, lut.reason),
        lut.names,
        tuple(vocab),
        palette,
    )
    return edited, tuple(edits)


def _placed_like(new: np.ndarray, old) -> jax.Array:
    """``new`` on the device (and with the commitment) of ``old``: a compiled program keyed
    on the old array's placement takes the new one without recompiling."""
    if isinstance(old, jax.Array) and getattr(old, "committed", False):
        return jax.device_put(new, old.sharding)
    return jnp.asarray(new)

"""Category hazard attributes: ``data/category_attributes.csv``, one row per category with
0/1 columns for hazard attributes (liquid, chemical, electronic, sharp, hot, flammable,
fragile, heavy, soft, support). The LLM prior's prompts and the prior rule files' patterns
read them; the graded ratings the synthetic world follows are :mod:`jaxrisk.prior.grades`."""

import os
from dataclasses import dataclass

import numpy as np

from jaxrisk.core.prior import category_index
from jaxrisk.readers.tables import read_rows
from jaxrisk.storage.shipped import data_path

SUPPORT = frozenset({"table", "desk", "counter", "work bench", "coffee table", "nightstand"})
"""Support surfaces: what objects stand on — carried over, never approached as a hazard, left
out of the hazard rankings and the calibration."""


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

"""Names that become parts of file names: portable, and unique within one output set."""

import re


def file_name(text: str, default: str = "x") -> str:
    """``text`` as a portable file-name part: runs of anything but letters, digits and
    ``._-`` become ``_``, leading and trailing ``.``/``_`` are dropped (no hidden files);
    ``default`` if nothing is left."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("._") or default


def unique_names(names: list[str]) -> list[str]:
    """``names`` with repeats suffixed ``-2``, ``-3``, ... (first occurrence unchanged)."""
    seen: dict[str, int] = {}
    out = []
    for name in names:
        seen[name] = seen.get(name, 0) + 1
        out.append(name if seen[name] == 1 else f"{name}-{seen[name]}")
    return out

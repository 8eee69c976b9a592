"""Names that become parts of file names: portable, and unique within one output set."""

import hashlib
import re

# the longest name part: a file system's limit is 255 bytes, and an output's temporary and
# previous copies add prefixes and suffixes (".tmp-XXXXXXXX", ".old-XXXXXXXX", ".json")
MAX_NAME = 128


def file_name(text: str, default: str = "x") -> str:
    """``text`` as a portable file-name part: runs of anything but letters, digits and
    ``._-`` become ``_``, leading and trailing ``.``/``_`` are dropped (no hidden files);
    ``default`` if nothing is left; longer than :data:`MAX_NAME`: its start and a digest of
    the whole (distinct texts stay distinct)."""
    name = re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("._") or default
    if len(name) > MAX_NAME:
        digest = hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()[:10]
        name = f"{name[: MAX_NAME - 11].rstrip('._')}-{digest}"
    return name


def unique_names(names: list[str]) -> list[str]:
    """``names`` with repeats suffixed ``-2``, ``-3``, ... (first occurrence unchanged)."""
    seen: dict[str, int] = {}
    out = []
    for name in names:
        seen[name] = seen.get(name, 0) + 1
        out.append(name if seen[name] == 1 else f"{name}-{seen[name]}")
    return out

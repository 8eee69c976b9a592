"""The one report of a checkpoint that does not fit its model: missing, unexpected and
mis-shaped entries, named (used for bundles, original RiskField checkpoints and DINOv3
safetensors alike)."""

from collections.abc import Mapping


def mismatch_report(
    expected: Mapping[str, object],
    found: Mapping[str, object],
    *,
    noun: str = "tensors",
    limit: int = 12,
) -> str | None:
    """What differs between two ``name → shape`` (or ``(shape, dtype)``) maps, or None.

    Example: ``missing tensors ['a.bias'], unexpected tensors ['b'], shape mismatches:
    a.weight: got (48, 47), expected (48, 48)``. Long lists are cut after ``limit`` names.
    """
    missing = sorted(set(expected) - set(found))
    unexpected = sorted(set(found) - set(expected))
    wrong = [
        f"{k}: got {_text(found[k])}, expected {_text(expected[k])}"
        for k in sorted(set(expected) & set(found))
        if found[k] != expected[k]
    ]
    parts = []
    if missing:
        parts.append(f"missing {noun} {_short(missing, limit)}")
    if unexpected:
        parts.append(f"unexpected {noun} {_short(unexpected, limit)}")
    if wrong:
        parts.append("shape mismatches: " + "; ".join(_short(wrong, limit)))
    return ", ".join(parts) if parts else None


def _text(spec) -> str:
    if isinstance(spec, tuple) and len(spec) == 2 and isinstance(spec[0], tuple):
        return f"{spec[0]} {spec[1]}"  # (shape, dtype)
    return str(spec)


def _short(items: list[str], limit: int) -> list[str]:
    return items if len(items) <= limit else [*items[:limit], f"... {len(items) - limit} more"]

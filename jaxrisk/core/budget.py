"""The memory budget: what one call may allocate, checked before it allocates anything.

A planner's sample count, a costmap's nodes, a curve's samples per second: any count a
user sets can ask for more memory than the machine has, and on a shared machine the
kernel's OOM killer then ends other people's work too. Every such count is turned into
an estimate of the bytes it needs (:func:`check_budget`, at the place the count is read)
and refused — one :class:`BudgetError` naming the option, the estimate and the budget —
before any of it is allocated.

The budget is 4 GiB unless set: ``JAXRISK_MEMORY_BUDGET=16GiB`` in the environment, the
commands' ``--memory-budget 16GiB``, or ``with memory_budget("16GiB"):`` around library
calls (``0`` or ``none``: no limit). Estimates are of the arrays a call holds at once (the
largest term, to within a small factor), not of a process's whole footprint.
"""

import contextlib
import contextvars
import math
import os
import re

DEFAULT = 4 * 2**30  # bytes
ENV = "JAXRISK_MEMORY_BUDGET"
_UNITS = {"": 1, "b": 1, "k": 1e3, "kb": 1e3, "kib": 2**10, "m": 1e6, "mb": 1e6,
          "mib": 2**20, "g": 1e9, "gb": 1e9, "gib": 2**30, "t": 1e12, "tb": 1e12,
          "tib": 2**40}  # fmt: skip
_limit: contextvars.ContextVar[float | None] = contextvars.ContextVar("memory_budget", default=None)


class BudgetError(ValueError):
    """A count whose memory would exceed the budget (raised before any allocation)."""


def parse_size(text, what: str = "memory budget") -> float:
    """``"4GiB"``, ``"512M"``, ``"2e9"``, ``1073741824`` → bytes; ``0``/``"none"``: no
    limit (``inf``)."""
    if isinstance(text, int | float) and not isinstance(text, bool):
        value = float(text)
    else:
        raw = str(text).strip().lower().replace(" ", "")
        if raw in ("none", "inf", "unlimited"):
            return math.inf
        found = re.fullmatch(r"([0-9]*\.?[0-9]+(?:e[+-]?[0-9]+)?)([a-z]*)", raw)
        if not found or found.group(2) not in _UNITS:
            raise ValueError(
                f"{what} must be a size such as 4GiB, 512MiB, 2e9 (bytes) or none, got {text!r}"
            )
        value = float(found.group(1)) * _UNITS[found.group(2)]
    if not value >= 0 or math.isnan(value):
        raise ValueError(f"{what} must be ≥ 0 bytes, got {text!r}")
    return math.inf if value == 0 else value


def budget() -> float:
    """The budget in force, bytes: :func:`memory_budget`'s, else ``$JAXRISK_MEMORY_BUDGET``,
    else 4 GiB."""
    if (set_here := _limit.get()) is not None:
        return set_here
    if (env := os.environ.get(ENV)) is not None and env.strip():
        return parse_size(env, f"${ENV}")
    return float(DEFAULT)


@contextlib.contextmanager
def memory_budget(size):
    """Calls inside the block may allocate up to ``size`` (``"16GiB"``, bytes; ``0``/
    ``"none"``: no limit)."""
    token = _limit.set(parse_size(size))
    try:
        yield
    finally:
        _limit.reset(token)


def size_text(nbytes: float) -> str:
    """``nbytes`` for people: ``18.5 GiB``."""
    if not math.isfinite(nbytes):
        return "no limit"
    for unit, scale in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if nbytes >= scale:
            return f"{nbytes / scale:.3g} {unit}"
    return f"{nbytes:.0f} B"


def check_budget(what: str, nbytes: float, hint: str = "") -> None:
    """Refuse ``what`` (the option and the count: ``"--dt 1e-07: 3.6e7 curve samples"``)
    when its estimated ``nbytes`` exceed the budget.

    Raises:
        BudgetError: naming ``what``, the estimate, the budget and how to change either.
    """
    limit = budget()
    if math.isinf(limit):
        return  # no limit
    if not nbytes <= limit:  # NaN or inf: over any finite budget
        estimate = size_text(nbytes) if math.isfinite(nbytes) else "an unbounded amount"
        raise BudgetError(
            f"{what} would take about {estimate}, over the memory budget of "
            f"{size_text(limit)}" + (f": {hint}" if hint else "")
            + f" (or raise the budget: --memory-budget, ${ENV})"
        )  # fmt: skip


FRAME_PIXEL_BYTES = 8  # a frame's pixel read: RGB and depth
HELD_PIXEL_BYTES = 24  # and per held object scored on it: the per-pixel fields in flight
# (distance, prior, viability, risk) and the risk/reason/category images


def check_frame_memory(
    what: str, frames: int, height: int, width: int, held: int = 1, hint: str = ""
):
    """Refuse ``frames`` frames of ``height × width`` held in memory at once (``held`` held
    objects scored on each) over the budget."""
    per_pixel = FRAME_PIXEL_BYTES + HELD_PIXEL_BYTES * max(held, 1)
    check_budget(
        f"{what}: {frames:,} frames of {height:,}×{width:,} at once",
        float(frames) * height * width * per_pixel,
        hint,
    )

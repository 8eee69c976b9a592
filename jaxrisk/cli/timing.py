"""A call's wall time and the part of it JAX spent compiling, from one run.

JAX reports each trace, lowering and backend compilation through :mod:`jax.monitoring`;
:func:`timed` listens while the call runs, so a command prints "3.52 s (3.10 s of it
compiling)" without running its program a second time.
"""

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

# the stages of turning a traced function into an executable, as JAX names its events
COMPILE_EVENTS = frozenset(
    {
        "/jax/core/compile/jaxpr_trace_duration",
        "/jax/core/compile/jaxpr_to_mlir_module_duration",
        "/jax/core/compile/backend_compile_duration",
    }
)

_lock = threading.Lock()
_open: list["_Seconds"] = []  # one per timed() call in progress
_listening = False


class _Seconds:
    """An accumulator (compared by identity: nested calls each keep their own)."""

    def __init__(self):
        self.value = 0.0


def _listen(event: str, seconds: float, **_) -> None:
    if event in COMPILE_EVENTS:
        with _lock:
            for acc in _open:
                acc.value += seconds


@dataclass(frozen=True)
class Timing:
    """A call's ``total`` seconds, ``compile`` of them tracing, lowering and compiling."""

    total: float
    compile: float

    @property
    def run(self) -> float:
        """Seconds without compilation."""
        return max(self.total - self.compile, 0.0)


def timed(fn: Callable, *args, **kwargs) -> tuple[object, Timing]:
    """``fn(*args, **kwargs)``, its results ready (``jax.block_until_ready``), and its
    :class:`Timing`."""
    import jax

    global _listening
    acc = _Seconds()
    with _lock:
        if not _listening:
            jax.monitoring.register_event_duration_secs_listener(_listen)
            _listening = True
        _open.append(acc)
    try:
        start = time.perf_counter()
        out = jax.block_until_ready(fn(*args, **kwargs))
        total = time.perf_counter() - start
    finally:
        with _lock:
            _open.remove(acc)
    return out, Timing(total, acc.value)

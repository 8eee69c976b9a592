"""Ctrl-C that stops a command promptly and cleanly, with exit code 130.

Python raises ``KeyboardInterrupt`` wherever the main thread happens to be. Inside JAX
that can be a garbage-collection callback (``_xla_gc_callback``), where the exception is
printed as "Exception ignored" and lost, so the run goes on and exits 0
(jax-ml/jax#18246, #14882); and leaving through interpreter shutdown while XLA's threads
are live crashed with SIGSEGV in our probes. So a command run from the terminal
(:func:`run_command`):

* raises ``KeyboardInterrupt`` only when the main thread is outside JAX, Flax, orbax,
  optax and tensorstore, not in a weak-reference callback, not inside the import machinery
  (whose module-lock callback would print the exception and lose it), not writing or reading arrays
  (:mod:`jaxrisk.storage.trees`, whose orbax threads must finish) and not swapping an output
  set in (:mod:`jaxrisk.writers.atomic`); elsewhere the interrupt is held and retried every
  50 ms until the stack is back in our code (a compiled call is never torn);
* on a second Ctrl-C, or 3 s without reaching such a point, removes the output sets in
  flight (:func:`jaxrisk.writers.atomic.discard_in_flight`) and ends the process at once;
* after an interrupt leaves with ``os._exit(130)`` once the error line is printed and the
  output sets are cleaned, never through interpreter shutdown.
"""

import os
import select
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable

RETRY_S = 0.05
PATIENCE_S = 3.0
_LIBRARIES = ("jax", "jaxlib", "flax", "orbax", "optax", "tensorstore")
# weak-reference callbacks swallow exceptions; orbax saves run in threads that the main
# thread's ``with`` waits for, and a swap's renames belong together: ``jaxrisk.storage.trees``
# and ``jaxrisk.writers.atomic`` are critical sections
_CALLBACKS = ("weakref", "_weakrefset", "jaxrisk.storage.trees", "jaxrisk.writers.atomic")
# the frame the signal lands in may be the import system's own (a module lock's weak-reference
# callback swallows the exception); a module's own code run by an import is fine
_IMPORT_MACHINERY = "<frozen importlib._bootstrap"
_pending: list[float] = []  # the time the interrupt came, while one is held
_keep: list[socket.socket] = []  # the wake-up socket pair lives as long as the process
_done = threading.Event()  # set when the command has returned


def _library_dirs() -> tuple[str, ...]:
    dirs = []
    for name in _LIBRARIES:
        module = sys.modules.get(name)
        path = getattr(module, "__file__", None) if module else None
        if path:
            dirs.append(os.path.dirname(os.path.abspath(path)) + os.sep)
    return tuple(dirs)


def _callback_files() -> tuple[str, ...]:
    return tuple(
        os.path.abspath(sys.modules[name].__file__)
        for name in _CALLBACKS
        if getattr(sys.modules.get(name), "__file__", None)
    )


def safe_to_raise(frame) -> bool:
    """Whether raising ``KeyboardInterrupt`` in ``frame`` (and the frames that called it)
    can neither be swallowed by a library callback nor tear a library's state."""
    if frame is not None and frame.f_code.co_filename.startswith(_IMPORT_MACHINERY):
        return False
    dirs, callbacks = _library_dirs(), _callback_files()
    while frame is not None:
        name = os.path.abspath(frame.f_code.co_filename)
        if name.startswith(dirs) or name in callbacks:
            return False
        frame = frame.f_back
    return True


def _leave_now() -> None:
    from jaxrisk.writers.atomic import discard_in_flight

    discard_in_flight()  # (a thread still writing into one may leave a remnant: the next
    # run's recover() removes it)
    _interrupted(fresh_line=True)  # (a progress bar may be mid-line)
    os._exit(130)


def _interrupted(fresh_line: bool = False) -> None:
    import logging

    from jaxrisk.cli.logs import emit_line, json_wanted

    if fresh_line and not json_wanted():
        sys.stderr.write("\n")
    emit_line(logging.ERROR, "interrupted")


def _on_signal(signum, frame) -> None:
    """The main thread's handler: raise where that is safe, else retry shortly."""
    if signum == signal.SIGINT:
        _pending.append(time.monotonic())
    if not _pending:
        return  # a stray timer
    if safe_to_raise(frame):
        _pending.clear()
        signal.setitimer(signal.ITIMER_REAL, 0)
        raise KeyboardInterrupt
    signal.setitimer(signal.ITIMER_REAL, RETRY_S)


def _watch(read_end: socket.socket) -> None:
    """A thread that sees each SIGINT as it arrives, even while the main thread is inside a
    compiled call: the second one, or :data:`PATIENCE_S` after the first, ends the run."""
    presses, first = 0, None
    while True:
        timeout = None if first is None else max(0.0, first + PATIENCE_S - time.monotonic())
        ready, _, _ = select.select([read_end], [], [], timeout)
        if _done.is_set():
            return  # the command has finished: nothing is left to stop
        if not ready:
            _leave_now()  # the main thread never reached a safe point
        for byte in read_end.recv(64):
            if byte == signal.SIGINT:
                presses += 1
                first = first or time.monotonic()
        if presses >= 2 and not _done.is_set():
            _leave_now()


def install() -> None:
    """Install the handling above for this process (main thread only)."""
    read_end, write_end = socket.socketpair()
    write_end.setblocking(False)
    signal.set_wakeup_fd(write_end.fileno(), warn_on_full_buffer=False)
    _keep.extend((read_end, write_end))
    threading.Thread(target=_watch, args=(read_end,), daemon=True, name="ctrl-c").start()
    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGALRM, _on_signal)


def run_command(main: Callable[[list[str] | None], int], argv: list[str] | None = None):
    """Run a command's ``main`` with the interrupt handling above, then exit with its code
    (after an interrupt by ``os._exit``, once the output sets in flight are removed)."""
    install()
    try:
        code = main(argv)
    except KeyboardInterrupt:  # raised before main could catch it
        _interrupted()
        code = 130
    # finished: an interrupt still held (it came while a compiled call was ending) has
    # nothing left to stop, and must not be raised during the exit
    _done.set()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.setitimer(signal.ITIMER_REAL, 0)
    _pending.clear()
    if code == 130:
        from jaxrisk.writers.atomic import discard_in_flight

        discard_in_flight()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(130)
    sys.exit(code)

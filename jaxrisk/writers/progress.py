"""Progress of long work: progress bars that one switch turns off, and log records of it.

Every long loop of the library (training epochs, dataset jobs, evaluation scenes, prior
ratings) goes through :func:`bar`: a ``tqdm`` bar on stderr, and — rate-limited, every
:data:`INTERVAL` seconds and at the end — an INFO record on the logger
``jaxrisk.progress`` with the fields ``desc``, ``n``, ``total``, ``elapsed_s`` and the bar's
postfix (e.g. the epoch's losses), and the attribute ``bar_shown`` (whether its bar is on
screen: a text log may leave those records out). The library logs through :mod:`logging` under
``jaxrisk.*`` and installs no handler but a :class:`logging.NullHandler`: your
application's logging configuration decides what is shown. The command line's
``--quiet``, ``--verbose`` and ``--log-json`` configure it (:mod:`jaxrisk.cli.logs`).

:func:`set_bars` turns every bar off (``--quiet``, ``--log-json``: the progress records
stay); it is a process-wide setting of the command line, never touched by traced code.
"""

import logging
import sys
import time

INTERVAL = 2.0  # seconds between two progress records of one bar

logging.getLogger("jaxrisk").addHandler(logging.NullHandler())
_log = logging.getLogger("jaxrisk.progress")
_bars = {"on": True}


def set_bars(on: bool) -> None:
    """Show (True, the default) or hide every progress bar of the library."""
    _bars["on"] = bool(on)


def bars_on() -> bool:
    """Whether progress bars are shown (:func:`set_bars`)."""
    return _bars["on"]


def _on_terminal() -> bool:
    """Whether stderr is a terminal: a bar redrawn into a file or a pipe is noise there (the
    progress records say it instead, a line every few seconds)."""
    try:
        return bool(sys.stderr.isatty())
    except (AttributeError, ValueError):
        return False


class Progress:
    """A ``tqdm`` bar that also logs its progress (use :func:`bar`).

    Iterate it, or call :meth:`update`; :meth:`set_postfix` adds fields to the bar and to
    the records. A context manager, like ``tqdm``.
    """

    def __init__(self, iterable, desc, total, enabled, records, **kwargs):
        from tqdm import tqdm

        if total is None and iterable is not None and hasattr(iterable, "__len__"):
            total = len(iterable)
        self.desc, self.total, self.n = desc, total, kwargs.get("initial", 0)
        self._records, self._postfix = records, {}
        self._start = self._last = time.monotonic()
        self._bar = tqdm(
            iterable,
            desc=desc,
            total=total,
            file=sys.stderr,
            disable=not (enabled and _bars["on"] and _on_terminal()),
            **kwargs,
        )

    def __iter__(self):
        for item in self._bar:
            yield item
            self._advance(1)

    def update(self, n: int = 1) -> None:
        """Advance by ``n`` items."""
        self._bar.update(n)
        self._advance(n)

    def set_postfix(self, **fields) -> None:
        """Values shown after the bar and carried by the progress records."""
        self._postfix.update(fields)
        self._bar.set_postfix(**fields)

    def _advance(self, n: int) -> None:
        self.n += n
        now = time.monotonic()
        done = self.total is not None and self.n >= self.total
        if done or now - self._last >= INTERVAL:
            self._last = now
            self._record(now)

    def _record(self, now: float) -> None:
        if not (self._records and _log.isEnabledFor(logging.INFO)):
            return
        total = "?" if self.total is None else self.total
        extra = ", ".join(f"{k} {_shown(v)}" for k, v in self._postfix.items())
        fields = dict(desc=self.desc, n=self.n, total=self.total, elapsed_s=now - self._start)
        fields.update({k: _scalar(v) for k, v in self._postfix.items()})
        _log.info(
            f"{self.desc}: {self.n}/{total}" + (f" ({extra})" if extra else ""),
            extra={"fields": fields, "bar_shown": not self._bar.disable},
        )

    def close(self) -> None:
        self._bar.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _scalar(value):
    """A JSON-ready scalar: numbers as floats or ints, anything else as text."""
    if isinstance(value, bool | int | float | str) or value is None:
        return value
    try:
        return float(value)
    except (TypeError, ValueError):
        return str(value)


def _shown(value) -> str:
    value = _scalar(value)
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def bar(
    iterable=None,
    *,
    desc: str,
    total: int | None = None,
    enabled: bool = True,
    records: bool = True,
    **kwargs,
) -> Progress:
    """A progress bar over ``iterable`` (or ``total`` items advanced with ``update``).

    Args:
        iterable: what to iterate (None: call :meth:`Progress.update`).
        desc: what is counted (the bar's label and the records' ``desc``).
        total: the number of items (default: ``len(iterable)``).
        enabled: False hides this bar (the records stay).
        records: False: no progress records either (a loop inside one that reports).
        **kwargs: passed to ``tqdm`` (e.g. ``unit="frame"``).

    Returns:
        A :class:`Progress`.
    """
    return Progress(iterable, desc, total, enabled, records, **kwargs)

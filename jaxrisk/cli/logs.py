"""How a command reports on stderr: log levels, ``--quiet``, ``--verbose`` and ``--log-json``.

Every command takes the same three options (:func:`add_logging_options`). The library logs through
:mod:`logging` under ``jaxrisk.*`` (:mod:`jaxrisk.writers.progress`); :func:`configure` gives
the ``jaxrisk`` logger one handler on stderr for the command's run:

- text (the default): INFO lines as they are, ``warning:``/``error:``/``debug:`` before the
  others; the progress records of a bar that is on screen are left out (it says the same);
- ``--log-json``: one JSON object per line (``time``, ``level``, ``logger``, ``message`` and
  the record's fields, e.g. a progress record's ``desc``, ``n``, ``total``, ``elapsed_s``,
  losses), progress bars off — for cluster jobs whose logs a collector parses;
- ``--quiet``: warnings and errors only, no progress bars; ``--verbose``: DEBUG too.

What a command *returns* (a ranking, a summary table) stays on stdout, as plain text.
"""

import contextlib
import json
import logging
import sys
import time

from jaxrisk.writers.text import visible

LOGGER = "jaxrisk"
_PREFIX = {logging.DEBUG: "debug: ", logging.WARNING: "warning: ", logging.ERROR: "error: "}


def add_logging_options(parser, _top: bool = True) -> None:
    """``--quiet``, ``--verbose`` and ``--log-json`` on ``parser`` and every subcommand
    below it (given before or after a command's name)."""
    import argparse

    # below the top, an option not given leaves the namespace alone (argparse would
    # otherwise reset `jaxrisk --quiet batch ...` to the subcommand's default)
    default = False if _top else argparse.SUPPRESS
    group = parser.add_argument_group("logging (stderr)")
    level = group.add_mutually_exclusive_group()
    level.add_argument(
        "-q",
        "--quiet",
        action="store_true",
        default=default,
        help="warnings and errors only, no progress bars",
    )
    level.add_argument(
        "-v", "--verbose", action="store_true", default=default, help="debug records too"
    )
    group.add_argument(
        "--log-json",
        action="store_true",
        default=default,
        help="log records as JSON lines (time, level, logger, message, fields); no bars",
    )
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                add_logging_options(sub, _top=False)


class _Stderr(logging.Handler):
    """Writes to whatever ``sys.stderr`` is when a record comes (tests swap it)."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            sys.stderr.write(self.format(record) + "\n")
            sys.stderr.flush()
        except Exception:  # noqa: BLE001 - logging must never end a command
            self.handleError(record)


class TextFormatter(logging.Formatter):
    """INFO as it is; other levels prefixed ``warning:``, ``error:``, ``debug:``."""

    def format(self, record: logging.LogRecord) -> str:
        text = record.getMessage()
        if record.exc_info and record.levelno < logging.ERROR:
            text += "\n" + self.formatException(record.exc_info)
        return _PREFIX.get(record.levelno, "") + visible(text)


class VisibleStream:
    """A text stream whose written text has its control characters spelled out
    (:func:`~jaxrisk.writers.text.visible`): a name a user gave — a category, a file name —
    can never set a terminal's title or clear its screen. Everything else is the stream's."""

    def __init__(self, stream):
        self._stream = stream

    def write(self, text: str) -> int:
        self._stream.write(visible(text))
        return len(text)

    def writelines(self, lines) -> None:
        for line in lines:
            self.write(line)

    def __getattr__(self, name: str):
        return getattr(self._stream, name)


@contextlib.contextmanager
def visible_stdout():
    """``sys.stdout`` as a :class:`VisibleStream` for the block."""
    before = sys.stdout
    sys.stdout = VisibleStream(before)
    try:
        yield
    finally:
        sys.stdout = before


class JsonFormatter(logging.Formatter):
    """One JSON object per record: ``time`` (UTC ISO 8601, ms), ``level``, ``logger``,
    ``message``, then the record's ``fields`` (non-finite numbers as null)."""

    def format(self, record: logging.LogRecord) -> str:
        from jaxrisk.writers.atomic import json_number

        stamp = time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(record.created))
        doc = dict(
            time=f"{stamp}.{int(record.msecs):03d}Z",
            level=record.levelname.lower(),
            logger=record.name,
            message=record.getMessage(),
        )
        for key, value in (getattr(record, "fields", None) or {}).items():
            doc.setdefault(key, json_number(value) if isinstance(value, float) else value)
        return json.dumps(doc, ensure_ascii=False, default=str)


class _HideShownBars(logging.Filter):
    """Text mode: the progress record of a bar that is on screen is left out (the bar says
    it); a hidden bar's records (``--no-progress``, not a terminal) are the progress."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not getattr(record, "bar_shown", False)


@contextlib.contextmanager
def configured(quiet: bool = False, verbose: bool = False, as_json: bool = False):
    """For the ``with`` block (one command): the ``jaxrisk`` logger's stderr handler, its
    level and the progress-bar switch; what was there before is restored after."""
    from jaxrisk.writers.progress import bars_on, set_bars

    logger = logging.getLogger(LOGGER)
    before = (logger.level, logger.propagate, bars_on())
    handler = _Stderr()
    handler.setFormatter(JsonFormatter() if as_json else TextFormatter())
    if not as_json:
        handler.addFilter(_HideShownBars())
    logger.addHandler(handler)
    logger.setLevel(logging.WARNING if quiet else logging.DEBUG if verbose else logging.INFO)
    logger.propagate = False  # one line per record, whatever the root logger has
    set_bars(not (quiet or as_json))
    try:
        yield logger
    finally:
        logger.removeHandler(handler)
        logger.setLevel(before[0])
        logger.propagate = before[1]
        set_bars(before[2])


def from_args(args):
    """:func:`configured` from a command's parsed options."""
    return configured(
        quiet=getattr(args, "quiet", False),
        verbose=getattr(args, "verbose", False),
        as_json=getattr(args, "log_json", False),
    )


_command_line: list[list[str]] = []  # the arguments of the command being run (main sets it)


def set_command_line(argv: list[str]) -> None:
    """The arguments the current command was given: what :func:`json_wanted` reads before
    (or without) a parse — a usage error, an interrupt, a cache warning at start-up."""
    _command_line[:] = [list(argv)]


def json_wanted() -> bool:
    """Whether the command line asks for ``--log-json`` (before ``--``)."""
    argv = _command_line[0] if _command_line else sys.argv[1:]
    words = argv[: argv.index("--")] if "--" in argv else argv
    return "--log-json" in words


def emit_line(level: int, message: str, **fields) -> None:
    """One line on stderr outside the logger (no command is configured yet, or it is
    ending): ``warning: …`` / ``error: …``, or one JSON record under ``--log-json``."""
    if json_wanted():
        record = _error_record(level, message)
        record.fields = fields
        sys.stderr.write(JsonFormatter().format(record) + "\n")
    else:
        sys.stderr.write(f"{_PREFIX.get(level, '')}{visible(message, newlines=False)}\n")
    sys.stderr.flush()


def error(message: str, args) -> None:
    """A command's closing ``error:`` line (its message without the prefix): plain text, or
    one JSON record with ``--log-json``."""
    if getattr(args, "log_json", False):
        sys.stderr.write(JsonFormatter().format(_error_record(logging.ERROR, message)) + "\n")
    else:
        sys.stderr.write(f"error: {visible(message, newlines=False)}\n")
    sys.stderr.flush()


def _error_record(level: int, message: str) -> logging.LogRecord:
    return logging.LogRecord("jaxrisk.cli", level, __file__, 0, message, None, None)


def log(name: str = "jaxrisk.cli") -> logging.Logger:
    """The logger commands report through."""
    return logging.getLogger(name)

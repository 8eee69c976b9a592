"""Help text every ``jaxrisk`` command shares: defaults shown, examples kept as written."""

import argparse
import sys

from jaxrisk.writers.atomic import check_output_set  # noqa: F401  (re-exported)


def terminal_text(doc: str | None) -> str | None:
    """A docstring as terminal text: RST double backticks dropped."""
    return None if doc is None else doc.replace("``", "")


USER_ERRORS = (ValueError, TypeError, OSError, ImportError)


def one_line(err: BaseException) -> str:
    """A user error as the single ``error:`` line a command ends with (progress bars still
    open are closed first, so the line starts a line of its own)."""
    tqdm = sys.modules.get("tqdm")
    for bar in list(getattr(getattr(tqdm, "tqdm", None), "_instances", ())):
        bar.close()
    return "error: " + " ".join(str(err).split())


def _bounded(kind, test, expected):
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None
        if not test(value):
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
        return value

    parse.__name__ = expected
    return parse


positive_int = _bounded(int, lambda v: v >= 1, "an integer ≥ 1")
at_least_two = _bounded(int, lambda v: v >= 2, "an integer ≥ 2")
non_negative_int = _bounded(int, lambda v: v >= 0, "an integer ≥ 0")
positive_float = _bounded(float, lambda v: v > 0 and v < float("inf"), "a number > 0")
rating_1_5 = _bounded(float, lambda v: 1 <= v <= 5, "a rating in 1…5")
non_negative_float = _bounded(float, lambda v: 0 <= v < float("inf"), "a number ≥ 0")


class Formatter(argparse.RawDescriptionHelpFormatter):
    """Descriptions and epilogs as written; ``(default: X)`` after the help of every option
    that does not mention its default already — ``(default: none)`` for an optional one
    that is off unless given."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        d = action.default
        if not action.option_strings or "default" in text or action.required:
            return text
        if d is False or d is argparse.SUPPRESS or action.nargs == 0:
            return text
        if d is None or d == []:
            return f"{text} (default: none)"
        return f"{text} (default: %(default)s)"


class _Commands(argparse._SubParsersAction):
    def add_parser(self, name, *, examples: tuple[str, ...] = (), **kwargs):
        """``examples``: command lines shown under ``examples:`` after the options."""
        if kwargs.get("help") and not kwargs.get("description"):
            kwargs["description"] = kwargs["help"][0].upper() + kwargs["help"][1:] + "."
        if examples:
            kwargs["epilog"] = "examples:\n" + "".join(f"  {line}\n" for line in examples)
        return super().add_parser(name, **kwargs)


class Parser(argparse.ArgumentParser):
    """An ArgumentParser with :class:`Formatter`; a subcommand without a description gets
    its one-line help as one; a usage error ends in one ``error:`` line (exit code 2), not
    argparse's usage block."""

    def error(self, message: str):
        import logging

        from jaxrisk.cli.logs import emit_line

        text = " ".join(message.split())
        emit_line(logging.ERROR, f"{self.prog}: {text} (see '{self.prog} --help')")
        self.exit(2)

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", Formatter)
        kwargs["description"] = terminal_text(kwargs.get("description"))
        kwargs["epilog"] = terminal_text(kwargs.get("epilog"))
        super().__init__(*args, **kwargs)
        self.register("action", "parsers", _Commands)

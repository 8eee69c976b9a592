"""``--memory-budget SIZE`` on every command (before or after its name): the most one
option may make the command allocate (:mod:`jaxrisk.core.budget`; default 4 GiB, or
``$JAXRISK_MEMORY_BUDGET``). A count over it ends in one ``error:`` line before any work."""

import argparse
import contextlib


def _budget_size(text: str) -> float:
    from jaxrisk.core.budget import parse_size

    try:
        return parse_size(text, "the budget")
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from err


def add_budget_option(parser, _top: bool = True) -> None:
    """``--memory-budget`` on ``parser`` and every subcommand below it."""
    from jaxrisk.core.budget import DEFAULT, ENV

    parser.add_argument(
        "--memory-budget",
        type=_budget_size,
        metavar="SIZE",
        default=None if _top else argparse.SUPPRESS,
        help=f"the most memory one option may make this command allocate, e.g. 16GiB, 512MiB "
        f"or none (default: ${ENV}, else {DEFAULT // 2**30} GiB); larger counts are refused "
        "before any work",
    )
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                add_budget_option(sub, _top=False)


def budget_of(args):
    """The budget of ``args`` in force while the command runs."""
    from jaxrisk.core.budget import memory_budget

    size = getattr(args, "memory_budget", None)
    return contextlib.nullcontext() if size is None else memory_budget(size)

"""Command line: ``jaxrisk demo | example | score | batch | plan | train | evaluate | bundle |
prior | report``.

Every user error ends in one ``error:`` line on stderr and exit code 2; Ctrl-C in one
``error: interrupted`` line and exit code 130 (``interrupts``); jaxrisk's own warnings
(e.g. bfloat16 asked for on a CPU that emulates it) in one ``warning:`` line.

One module per command, named after it: ``demo``, ``example``, ``score`` (with
``recordings`` and ``models``/``options``: what it builds from its options), ``batch``,
``plan`` (every planner, the corridor included), ``train``, ``adapt``, ``build_default``,
``evaluate``, ``bundle``, ``prior`` (``build`` and ``list-objects``; ``prior_show``,
``prior_diff`` and ``prior_set``), ``report`` (report.html of a job or an evaluation);
``help`` (shared help text and argument types),
``compile_cache`` (the persistent XLA cache), ``distributed`` (multi-process jobs) and
``logs`` (``--quiet``, ``--verbose``, ``--log-json`` on every command), ``budget``
(``--memory-budget`` on every command) and ``timing`` (a call's time and its compilation,
from one run).
"""

import argparse
import logging
import warnings

from jaxrisk.cli.help import USER_ERRORS, Parser, one_line
from jaxrisk.cli.interrupts import run_command

EXAMPLES = """examples:
  jaxrisk demo --out out/                        # the embedded default on a synthetic scene
  jaxrisk score --backbone facebook/dinov3-vitl16-pretrain-lvd1689m --bundle B \\
      --input scene/ --distance depth --out scores/   # any recording kind: see score --help
  jaxrisk batch --backbone dino/ --manifest recordings.txt --distance depth --out scores/
  jaxrisk plan --input obs.npz --start 0 0 0.6 --goal 0.3 0 0.6 --out plan/
  jaxrisk train --recordings recs/*.npz --out B
  jaxrisk evaluate --out eval/                     # the paper's experiments, held-out scenes
  jaxrisk bundle import-original --checkpoint best.pt --lut-model lut_model/ --out B

Every user error ends in one 'error:' line and exit code 2; Ctrl-C in exit code 130.
"""


def parser() -> argparse.ArgumentParser:
    # the commands are imported here, not at import time: Ctrl-C handling is installed
    # before anything slow runs (:func:`entry`)
    from jaxrisk.cli import (
        adapt,
        batch,
        budget,
        build_default,
        bundle,
        demo,
        evaluate,
        example,
        logs,
        plan,
        prior,
        report,
        score,
        train,
    )

    p = Parser(
        prog="jaxrisk",
        description="Semantic-metric Bayesian risk fields in JAX: score RGB-D recordings and "
        "rollouts for a held object, plan on risk maps, train and import models.",
        epilog=EXAMPLES,
    )
    sub = p.add_subparsers(dest="command", required=True)
    commands = (demo, example, score, batch, plan, train, adapt, build_default, evaluate, bundle)
    for command in (*commands, prior, report):
        command.add_parser(sub)
    logs.add_logging_options(p)
    budget.add_budget_option(p)
    return p


def _show_warning(message, category, filename, lineno, file=None, line=None, *, shown):
    from jaxrisk.cli.compile_cache import forget
    from jaxrisk.cli.logs import log

    if category.__module__.startswith("jaxrisk."):
        log().warning(str(message))
    elif (program := forget(str(message))) is not None:
        log().warning(
            f"a damaged compilation cache entry of {program!r} was removed; it is compiled again"
        )
    else:
        shown(message, category, filename, lineno, file, line)


def main(argv: list[str] | None = None) -> int:
    import sys

    from jaxrisk.cli import budget, logs

    logs.set_command_line(sys.argv[1:] if argv is None else argv)
    p = parser()
    args = p.parse_args(argv)
    if getattr(args, "quiet", False) and getattr(args, "verbose", False):  # one each side
        p.error("argument --verbose/-v: not allowed with argument --quiet/-q")
    with logs.from_args(args), budget.budget_of(args), logs.visible_stdout():
        try:
            with warnings.catch_warnings():
                shown = warnings.showwarning
                warnings.showwarning = lambda *a, **k: _show_warning(*a, **k, shown=shown)
                return args.func(args)
        except BrokenPipeError:  # `jaxrisk prior show | head`: the reader has what it wanted
            _quiet_stdout()
            return 141  # as a process ended by SIGPIPE
        except USER_ERRORS as err:
            logs.error(one_line(err).removeprefix("error: "), args)
            return 2
        except KeyboardInterrupt:  # outputs are written atomically: nothing half-written remains
            logs.error("interrupted", args)
            return 130
        except Exception as err:  # a bug: its traceback, as one JSON record under --log-json
            if not getattr(args, "log_json", False):
                raise
            import traceback

            logs.emit_line(
                logging.CRITICAL,
                f"internal error: {type(err).__name__}: {err}",
                traceback=traceback.format_exc(),
            )
            return 1


def _quiet_stdout() -> None:
    """Point stdout at /dev/null: the interpreter's last flush must not fail again."""
    import os
    import sys

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass


def entry() -> None:
    """The ``jaxrisk`` console command: :func:`main` with clean Ctrl-C handling
    (:mod:`jaxrisk.cli.interrupts`) and JAX's persistent compilation cache
    (:mod:`jaxrisk.cli.compile_cache`)."""
    from jaxrisk.cli import compile_cache

    compile_cache.enable()
    run_command(main)


if __name__ == "__main__":
    entry()

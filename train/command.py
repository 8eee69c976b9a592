"""Running a training-side command on its own (``python -m jaxrisk.train.run …``): the
same arguments and the same one-line errors as under ``jaxrisk``."""

import sys
from collections.abc import Callable


def standalone(
    prog: str, doc: str, add_arguments: Callable, run: Callable
) -> Callable[[list[str] | None], int]:
    """A ``main(argv)`` for a command given its argument builder and its ``run(args)``."""

    def main(argv: list[str] | None = None) -> int:
        from jaxrisk.cli.help import USER_ERRORS, Parser, one_line

        p = Parser(prog=prog, description=doc)
        add_arguments(p)
        try:
            return run(p.parse_args(argv))
        except USER_ERRORS as err:
            print(one_line(err), file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print("error: interrupted", file=sys.stderr)
            return 130

    return main

"""Running a training-side command on its own (``python -m jaxrisk.train.run …``): the
same arguments and the same one-line errors as under ``jaxrisk``."""

import argparse
import sys
from collections.abc import Callable


def standalone(
    prog: str, doc: str, add_arguments: Callable, run: Callable
) -> Callable[[list[str] | None], int]:
    """A ``main(argv)`` for a command given its argument builder and its ``run(args)``."""

    def main(argv: list[str] | None = None) -> int:
        p = argparse.ArgumentParser(
            prog=prog, description=doc, formatter_class=argparse.RawDescriptionHelpFormatter
        )
        add_arguments(p)
        try:
            return run(p.parse_args(argv))
        except (ValueError, TypeError, OSError) as err:
            print(f"error: {err}", file=sys.stderr)
            return 2

    return main

"""Running a training-side command on its own (``python -m jaxrisk.train.run …``): the
same arguments and the same one-line errors as under ``jaxrisk``."""

import os
import sys
from collections.abc import Callable

from jaxrisk.io.atomic import check_output_set
from jaxrisk.world.shipped import refuse_embedded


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


def check_output(
    out: str, overwrite: bool, checkpoints: str | None = None, embedded: bool = False
) -> None:
    """Fail before any work if the bundle (or a checkpoint) would be refused at the end:
    ``out`` exists without ``overwrite``, is not a bundle, cannot be written, or is the
    embedded default (unless ``embedded``: ``build-default``); ``checkpoints`` is a file or
    cannot be written."""
    if not embedded:
        refuse_embedded(out)
    if os.path.exists(out) and not overwrite:
        raise FileExistsError(f"{out!r} exists; pass --overwrite to replace it")
    check_output_set(out, "meta.json", "bundle")
    if checkpoints is not None:
        if os.path.exists(checkpoints) and not os.path.isdir(checkpoints):
            raise ValueError(f"--checkpoints {checkpoints!r} is a file, expected a directory")
        check_output_set(
            os.path.join(checkpoints, "last"), "meta.json", "checkpoint", "--checkpoints"
        )

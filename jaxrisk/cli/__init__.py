"""Command line: ``jaxrisk demo | score | example | plan | train | build-default``.

Every user error ends in one ``error:`` line on stderr and exit code 2; Ctrl-C in one
``error: interrupted`` line and exit code 130.
"""

import argparse
import sys

from jaxrisk.cli import planning, score, scoring, training


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="jaxrisk", description="Semantic-metric Bayesian risk fields in JAX."
    )
    sub = p.add_subparsers(dest="command", required=True)
    scoring.add_parsers(sub)
    score.add_parser(sub)
    planning.add_parsers(sub)
    training.add_parsers(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, TypeError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # outputs are written atomically: nothing half-written remains
        print("error: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

"""``jaxrisk train`` and ``jaxrisk build-default``: the training side from the command line.

The commands' own modules are light (their pipelines are imported when they run), so
building this parser costs nothing.
"""


def add_parsers(sub) -> None:
    from jaxrisk.cli import adapt_command, build_default
    from jaxrisk.cli import train_run as run

    for name, command, text in (
        ("train", run, "train a bundle on your recordings"),
        ("adapt", adapt_command, "adapt a trained bundle to new demonstrations in seconds"),
        ("build-default", build_default, "rebuild the embedded default bundle"),
    ):
        p = sub.add_parser(name, help=text, description=command.__doc__.split("\n\n")[0])
        command.add_arguments(p)
        p.set_defaults(func=command.run)

"""``jaxrisk train`` and ``jaxrisk build-default``: the training side from the command line.

The commands' own modules are light (their pipelines are imported when they run), so
building this parser costs nothing.
"""


def add_parsers(sub) -> None:
    from jaxrisk.cli import adapt_command, build_default
    from jaxrisk.cli import train_run as run

    for name, command, text, examples in (
        ("train", run, "train a bundle on your recordings", (
            "jaxrisk train --recordings recs/*.npz --out my_bundle",
            "jaxrisk train --recordings recs/ --ratings prior/ratings.csv --out B "
            "--checkpoints ckpt/ --resume",
            "jaxrisk train --recordings recs/ --out B5 --ensemble 5",
        )),
        ("adapt", adapt_command, "adapt a trained bundle to new demonstrations in seconds", (
            "jaxrisk adapt --bundle B --recordings new1.npz new2/ --out B2",
            "jaxrisk adapt --bundle B --recordings new/ --ratings new.csv --out B2",
        )),
        ("build-default", build_default, "rebuild the embedded default bundle", (
            "jaxrisk build-default --out jaxrisk/data/default_bundle",
        )),
    ):  # fmt: skip
        p = sub.add_parser(
            name, help=text, description=command.__doc__.split("\n\n")[0], examples=examples
        )
        command.add_arguments(p)
        p.set_defaults(func=command.run)

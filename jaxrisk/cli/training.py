"""``jaxrisk train`` and ``jaxrisk build-default``: the training side from the command line."""


def cmd_train(args) -> int:
    from jaxrisk.train import run

    return run.run(args)


def cmd_build_default(args) -> int:
    from jaxrisk.train import build_default

    return build_default.run(args)


def add_parsers(sub) -> None:
    from jaxrisk.train import build_default, run

    tr = sub.add_parser(
        "train",
        help="train a bundle on your recordings",
        description=run.__doc__.split("\n\n")[0],
    )
    run.add_arguments(tr)
    tr.set_defaults(func=cmd_train)
    bd = sub.add_parser(
        "build-default",
        help="rebuild the embedded default bundle from the synthetic world",
        description=build_default.__doc__.split("\n\n")[0],
    )
    build_default.add_arguments(bd)
    bd.set_defaults(func=cmd_build_default)

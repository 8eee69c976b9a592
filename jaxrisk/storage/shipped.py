"""What ships with the package: the paper's 338 categories, the offline prior's data files
and the embedded default bundle (trained on the synthetic world; rebuild it with
``jaxrisk build-default``)."""

import os
from importlib import resources

from jaxrisk.writers.atomic import check_output_set

DEFAULT_RECORDINGS = 1800
"""Synthetic recordings (``0…n−1`` of the world's seed) the embedded default is trained on;
also what the evaluation's learned policy clones, so both learn from the same carries."""


def data_path(name: str) -> str:
    """Path of a file in the package's ``data/`` folder."""
    return str(resources.files("jaxrisk").joinpath("data", name))


def categories() -> tuple[str, ...]:
    """The paper's 338 object categories, in the default bundle's order."""
    with open(data_path("object_categories.txt"), encoding="utf-8") as f:
        return tuple(line.strip() for line in f if line.strip())


def default_bundle_path() -> str:
    return data_path("default_bundle")


def refuse_embedded(out: str, option: str = "--out") -> None:
    """Refuse to write a bundle over the embedded default (the package's own data: every
    command's ``--bundle`` default); ``jaxrisk build-default`` is how it is rebuilt."""
    if os.path.realpath(out) == os.path.realpath(default_bundle_path()):
        raise ValueError(
            f"{option} {out!r} is the embedded default bundle, which commands never change: "
            "write the result elsewhere with --out DIR (jaxrisk build-default rebuilds it)"
        )


def default_bundle():
    """Load the shipped default bundle (64-d synthetic features; not for real DINOv3 features).

    Raises:
        FileNotFoundError: the package was installed without it.
    """
    from jaxrisk.storage.bundles import load_bundle

    path = default_bundle_path()
    if not os.path.isfile(os.path.join(path, "meta.json")):
        raise FileNotFoundError(
            f"the default bundle is missing at {path}; rebuild it with "
            "`jaxrisk build-default --out jaxrisk/data/default_bundle`"
        )
    return load_bundle(path)


def check_bundle_output(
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

"""The embedded default bundle, trained on the synthetic world.

Rebuild it with ``python -m train.build_default``.
"""

import os
from importlib import resources

from jaxrisk.bundle import ModelBundle
from jaxrisk.checkpoint import load_bundle


def default_bundle_path() -> str:
    return str(resources.files("jaxrisk").joinpath("data/default_bundle"))


def default_bundle() -> ModelBundle:
    """Load the shipped default bundle (64-d synthetic features; not for real DINOv3 features).

    Raises:
        FileNotFoundError: the package was installed without it.
    """
    path = default_bundle_path()
    if not os.path.isfile(os.path.join(path, "meta.json")):
        raise FileNotFoundError(
            f"the default bundle is missing at {path}; rebuild it with "
            "`python -m train.build_default --out jaxrisk/data/default_bundle`"
        )
    return load_bundle(path)

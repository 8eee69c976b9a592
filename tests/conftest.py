"""Shared fixtures: tiny models and LUTs, no downloads."""

import os
import tempfile

os.environ.setdefault("HF_HUB_OFFLINE", "1")
# the ``python -m jaxrisk`` runs of the tests keep their compilation cache out of $HOME
os.environ.setdefault(
    "JAXRISK_COMPILATION_CACHE", os.path.join(tempfile.gettempdir(), "jaxrisk-tests-xla")
)

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from jaxrisk import RiskFieldConfig, random_bundle  # noqa: E402

from .ensemble_helpers import ens_frames, ensemble  # noqa: E402, F401

CATEGORIES = ("solo cup", "laptop", "table", "knife", "person", "cereal box")


@pytest.fixture(scope="session")
def bundle():
    return random_bundle(RiskFieldConfig.tiny(), CATEGORIES, centroids_per_category=2, seed=3)


@pytest.fixture
def rng():
    return np.random.default_rng(0)

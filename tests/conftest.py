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


def _compilation_cache() -> None:
    """The test processes keep JAX's persistent compilation cache too (the same folder as
    the command runs above, per CPU): set through ``jax.config``, not the environment, so
    the commands the tests start still see no ``JAX_COMPILATION_CACHE_DIR`` of their own.
    ``JAXRISK_TEST_CACHE=off`` turns it off."""
    if os.environ.get("JAXRISK_TEST_CACHE", "").lower() in {"0", "off", "false", "no"}:
        return
    import jax

    from jaxrisk.cli import compile_cache

    path = compile_cache.cache_dir({compile_cache.ENV: os.environ[compile_cache.ENV]})
    if path is None or os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return
    os.makedirs(path, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", compile_cache.MIN_COMPILE_S)
    jax.config.update("jax_compilation_cache_max_size", compile_cache.MAX_BYTES)


_compilation_cache()


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """Each test module's compiled programs are released after it. XLA maps every compiled
    program's code into memory (~6 mappings each); a worker that kept the whole suite's
    programs would reach the kernel's limit (``vm.max_map_count``, 65,530 here) and crash
    inside XLA while compiling or loading a program. Programs a later module needs again
    come back from the persistent compilation cache."""
    yield
    import gc

    import jax

    jax.clear_caches()
    gc.collect()


from jaxrisk import RiskFieldConfig, random_bundle  # noqa: E402

from .ensemble_helpers import ens_frames, ensemble  # noqa: E402, F401

# the heaviest files first, so that the two workers end together (longest jobs first);
# the order within each group stays the collection's
HEAVY_FIRST = ("tests/train/", "tests/evaluate/", "tests/test_docs.py", "tests/cli/", "tests/jobs/")


def pytest_collection_modifyitems(items) -> None:
    def rank(item) -> int:
        return next((i for i, p in enumerate(HEAVY_FIRST) if item.nodeid.startswith(p)), 99)

    items.sort(key=rank)


CATEGORIES = ("solo cup", "laptop", "table", "knife", "person", "cereal box")


@pytest.fixture(scope="session")
def bundle():
    return random_bundle(RiskFieldConfig.tiny(), CATEGORIES, centroids_per_category=2, seed=3)


@pytest.fixture
def rng():
    return np.random.default_rng(0)

"""Module paths of earlier releases, kept one release as deprecated aliases.

Importing an old path (``import jaxrisk.io.bundles``, ``from jaxrisk.core.riskmap import
RiskMap``) warns with a :class:`DeprecationWarning` naming the new path and gives the new
module itself (the same object: patching it patches the module in use). ``jaxrisk.io``
itself is an empty package whose old submodules resolve the same way.
"""

import importlib
import importlib.abc
import importlib.machinery
import sys
import types
import warnings

MOVED = {
    "jaxrisk.core.quantile": "jaxrisk.core.values",
    "jaxrisk.core.cell_scoring": "jaxrisk.core.score",
    "jaxrisk.core.centroids": "jaxrisk.core.stages",
    "jaxrisk.core.resize": "jaxrisk.core.stages",
    "jaxrisk.core.batch": "jaxrisk.core.inputs",
    "jaxrisk.core.riskmap": "jaxrisk.maps.riskmap",
    "jaxrisk.core.mapper": "jaxrisk.maps.build",
    "jaxrisk.core.map_values": "jaxrisk.maps.query",
    "jaxrisk.core.buffer": "jaxrisk.maps.buffer",
    "jaxrisk.core.radius": "jaxrisk.maps.radius",
    "jaxrisk.core.costmap": "jaxrisk.maps.costmap",
    "jaxrisk.core.costmap_build": "jaxrisk.maps.costmap_build",
    "jaxrisk.io.bundles": "jaxrisk.storage.bundles",
    "jaxrisk.io.bundle_integrity": "jaxrisk.storage.integrity",
    "jaxrisk.io.trees": "jaxrisk.storage.trees",
    "jaxrisk.io.interop": "jaxrisk.storage.interop",
    "jaxrisk.io.original": "jaxrisk.storage.original",
    "jaxrisk.io.keys": "jaxrisk.storage.keys",
    "jaxrisk.world.shipped": "jaxrisk.storage.shipped",
    "jaxrisk.io.sources": "jaxrisk.readers.sources",
    "jaxrisk.io.frames": "jaxrisk.readers.frames",
    "jaxrisk.io.authors": "jaxrisk.readers.authors",
    "jaxrisk.io.video": "jaxrisk.readers.video",
    "jaxrisk.io.rosbag": "jaxrisk.readers.rosbag",
    "jaxrisk.io.recording": "jaxrisk.readers.recording",
    "jaxrisk.io.arrays": "jaxrisk.readers.arrays",
    "jaxrisk.io.intrinsics": "jaxrisk.readers.intrinsics",
    "jaxrisk.io.poses": "jaxrisk.readers.poses",
    "jaxrisk.io.inputs": "jaxrisk.readers.observation",
    "jaxrisk.io.tables": "jaxrisk.readers.tables",
    "jaxrisk.io.atomic": "jaxrisk.writers.atomic",
    "jaxrisk.io.outputs": "jaxrisk.writers.results",
    "jaxrisk.io.score_outputs": "jaxrisk.writers.recording_outputs",
    "jaxrisk.io.media": "jaxrisk.writers.media",
    "jaxrisk.io.pictures": "jaxrisk.writers.pictures",
    "jaxrisk.io.plans": "jaxrisk.writers.plans",
    "jaxrisk.io.maps": "jaxrisk.writers.maps",
    "jaxrisk.io.ply": "jaxrisk.writers.ply",
    "jaxrisk.io.corridors": "jaxrisk.writers.corridors",
    "jaxrisk.io.corridor_picture": "jaxrisk.writers.corridor_picture",
    "jaxrisk.io.costmaps": "jaxrisk.writers.costmaps",
    "jaxrisk.io.streaming": "jaxrisk.jobs.stream",
    "jaxrisk.io.manifest": "jaxrisk.jobs.manifest",
    "jaxrisk.io.prefetch": "jaxrisk.jobs.prefetch",
    "jaxrisk.io.batch": "jaxrisk.jobs.job",
    "jaxrisk.io.batch_inputs": "jaxrisk.jobs.inputs",
    "jaxrisk.io.batch_records": "jaxrisk.jobs.folder",
    "jaxrisk.io.batch_merge": "jaxrisk.jobs.merge",
    "jaxrisk.io.digests": "jaxrisk.jobs.digests",
    "jaxrisk.io.prior_rules": "jaxrisk.world.rule_files",
    "jaxrisk.train.run": "jaxrisk.cli.train_run",
    "jaxrisk.train.build_default": "jaxrisk.cli.build_default",
    "jaxrisk.train.adapt_command": "jaxrisk.cli.adapt_command",
}
"""Old module path → new module path."""

_OLD_PACKAGES = ("jaxrisk.io",)


def _warn(old: str, new: str) -> None:
    warnings.warn(
        f"{old} moved to {new}; the old path goes in the next release",
        DeprecationWarning,
        stacklevel=3,
    )


def _submodule(package: str):
    def get(name: str):
        if f"{package}.{name}" in MOVED:
            return importlib.import_module(f"{package}.{name}")
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    return get


class _Alias(importlib.abc.Loader):
    def __init__(self, new: str | None):
        self.new = new
        self.spec = None

    def create_module(self, spec):
        if self.new is None:  # the emptied package itself
            module = types.ModuleType(spec.name, "Moved: see jaxrisk._moved.MOVED.")
            module.__path__ = []
            module.__getattr__ = _submodule(spec.name)  # jaxrisk.io.bundles without an import
            return module
        _warn(spec.name, self.new)
        module = importlib.import_module(self.new)
        self.spec = module.__spec__  # the import system overwrites it with the alias's
        return module

    def exec_module(self, module) -> None:
        if self.spec is not None:
            module.__spec__ = self.spec


class _Finder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path=None, target=None):
        if fullname in MOVED:
            return importlib.machinery.ModuleSpec(fullname, _Alias(MOVED[fullname]))
        if fullname in _OLD_PACKAGES:
            return importlib.machinery.ModuleSpec(fullname, _Alias(None), is_package=True)
        return None


def install_aliases() -> None:
    """Put the alias finder first on ``sys.meta_path`` (once)."""
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.insert(0, _Finder())

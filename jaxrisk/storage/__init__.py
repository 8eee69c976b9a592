"""Models on disk: ``bundles`` (a :class:`~jaxrisk.ModelBundle` with orbax, sealed and
checksummed by ``integrity``; ``trees`` for nested arrays), ``interop`` and ``original``
(the original authors' PyTorch checkpoints and their ``lut_model/``), ``keys`` (the one
report of a checkpoint that does not fit its model) and ``shipped`` (what ships with the
package: the 338 categories, the offline prior's data files, the embedded default bundle).
"""

from typing import TYPE_CHECKING

from jaxrisk._exports import lazy_exports

if TYPE_CHECKING:  # what type checkers and IDEs see; at run time names load on first use
    from jaxrisk.storage.bundles import bundle_prior as bundle_prior
    from jaxrisk.storage.bundles import load_bundle as load_bundle
    from jaxrisk.storage.bundles import save_bundle as save_bundle
    from jaxrisk.storage.interop import load_original_checkpoint as load_original_checkpoint
    from jaxrisk.storage.original import import_original as import_original
    from jaxrisk.storage.shipped import categories as categories
    from jaxrisk.storage.shipped import default_bundle as default_bundle
    from jaxrisk.storage.shipped import default_bundle_path as default_bundle_path

_API = {
    "jaxrisk.storage.bundles": ("bundle_prior", "load_bundle", "save_bundle"),
    "jaxrisk.storage.interop": ("load_original_checkpoint",),
    "jaxrisk.storage.original": ("import_original",),
    "jaxrisk.storage.shipped": ("categories", "default_bundle", "default_bundle_path"),
}
__getattr__, __dir__, __all__ = lazy_exports(__name__, _API)

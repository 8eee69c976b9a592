"""Lazy re-exports: a package's public names, imported from their modules on first use.

Every package's ``__init__`` lists its public names here, so ``jaxrisk.maps.RiskMap`` is
the spelling users write while the modules behind it stay free to move; importing a
package, or one of its light modules (``jaxrisk.writers.atomic``), pulls in nothing else.
Type checkers and IDEs see the names through each ``__init__``'s ``TYPE_CHECKING`` block.
"""

import importlib
from collections.abc import Callable, Mapping


def lazy_exports(
    package: str, api: Mapping[str, tuple[str, ...]]
) -> tuple[Callable[[str], object], Callable[[], list[str]], list[str]]:
    """``(__getattr__, __dir__, __all__)`` for ``package`` from ``{module: names}``."""
    where = {name: module for module, names in api.items() for name in names}
    if len(where) != sum(len(names) for names in api.values()):
        raise ValueError(f"{package}: a public name is exported from two modules")
    public = sorted(where)

    def __getattr__(name: str):
        if name in where:
            value = getattr(importlib.import_module(where[name]), name)
            setattr(importlib.import_module(package), name, value)
            return value
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        return sorted({*vars(importlib.import_module(package)), *public})

    return __getattr__, __dir__, public

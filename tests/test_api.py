"""The curated top-level API and each package's public names: explicit, typed, light, one
way to do each thing; names outside them are not attributes."""

import ast
import importlib
import os
import subprocess
import sys

import pytest

import jaxrisk

INIT = os.path.join(os.path.dirname(jaxrisk.__file__), "__init__.py")


PACKAGES = (
    "core", "maps", "readers", "writers", "storage", "prior", "backbone", "plan", "world",
    "train", "evaluate", "jobs",
)  # fmt: skip


def _type_checking_imports(init: str = INIT) -> dict[str, str]:
    tree = ast.parse(open(init).read())
    block = next(
        n
        for n in tree.body
        if isinstance(n, ast.If) and getattr(n.test, "id", "") == "TYPE_CHECKING"
    )
    out = {}
    for node in block.body:
        assert isinstance(node, ast.ImportFrom)
        for alias in node.names:
            assert alias.asname == alias.name, f"{alias.name}: re-export as `X as X`"
            out[alias.name] = node.module
    return out


def test_the_api_is_curated_and_every_name_resolves():
    assert 25 <= len(jaxrisk.__all__) <= 35
    for name in jaxrisk.__all__:
        value = getattr(jaxrisk, name)
        assert value.__module__.startswith("jaxrisk."), name


def test_type_checkers_see_exactly_the_api():
    seen = _type_checking_imports()
    assert sorted(seen) == jaxrisk.__all__
    for name, module in seen.items():
        assert getattr(importlib.import_module(module), name) is getattr(jaxrisk, name)


def test_import_jaxrisk_is_light():
    code = "import sys, jaxrisk\nprint('jax' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.stdout.strip() == "False", out.stderr


@pytest.mark.parametrize(
    "name", ["build_risk_map_unchecked", "export_map", "DINOv3", "rank_rollouts"]
)
def test_names_outside_the_api_are_not_top_level(name):
    with pytest.raises(AttributeError, match=f"no attribute '{name}'"):
        getattr(jaxrisk, name)


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'scorer'"):
        jaxrisk.scorer  # noqa: B018


@pytest.mark.parametrize("package", PACKAGES)
def test_each_package_exports_its_public_names(package):
    """``jaxrisk.<package>.<Name>`` for every name a user needs from it: each resolves to an
    object defined inside the package, type checkers see the same names, and none hides one
    of the package's modules."""
    mod = importlib.import_module(f"jaxrisk.{package}")
    seen = _type_checking_imports(mod.__file__)
    assert mod.__all__ and sorted(seen) == mod.__all__
    folder = os.path.dirname(mod.__file__)
    modules = {n[:-3] for n in os.listdir(folder) if n.endswith(".py")}
    for name in mod.__all__:
        value = getattr(mod, name)
        assert value is getattr(importlib.import_module(seen[name]), name)
        assert seen[name].startswith(f"jaxrisk.{package}."), name
        assert name not in modules, f"jaxrisk.{package}.{name} would hide its module"
        assert name in dir(mod)
    with pytest.raises(AttributeError, match=f"module 'jaxrisk.{package}' has no attribute"):
        mod.no_such_name  # noqa: B018


def test_a_light_module_stays_light():
    """A package's exports load on first use: the atomic writer pulls in no jax."""
    code = "import sys, jaxrisk.writers.atomic, jaxrisk.readers\nprint('jax' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.stdout.strip() == "False", out.stderr

"""The curated top-level API: explicit, typed, light, one way to do each thing;
names outside it are not top-level attributes."""

import ast
import importlib
import os
import subprocess
import sys

import pytest

import jaxrisk

INIT = os.path.join(os.path.dirname(jaxrisk.__file__), "__init__.py")


def _type_checking_imports() -> dict[str, str]:
    tree = ast.parse(open(INIT).read())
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


@pytest.mark.parametrize("name", ["build_map", "export_map", "DINOv3", "rank_rollouts"])
def test_names_outside_the_api_are_not_top_level(name):
    with pytest.raises(AttributeError, match=f"no attribute '{name}'"):
        getattr(jaxrisk, name)


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'scorer'"):
        jaxrisk.scorer  # noqa: B018

"""The curated top-level API: explicit, typed, light, one way to do each thing; the
previous release's names still work, with a warning naming the new spelling."""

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


@pytest.mark.parametrize(
    "name,module",
    [("build_map", "jaxrisk.maps.riskmap"), ("export_map", "jaxrisk.writers.maps"),
     ("DINOv3", "jaxrisk.backbone.model"), ("rank_rollouts", "jaxrisk.maps.query")],
)  # fmt: skip
def test_previous_names_warn_and_give_the_same_object(name, module):
    with pytest.warns(DeprecationWarning, match="next release"):
        value = getattr(jaxrisk, name)
    assert value is getattr(importlib.import_module(module), name)


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'scorer'"):
        jaxrisk.scorer  # noqa: B018

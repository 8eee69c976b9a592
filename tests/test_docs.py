"""The documentation: the site builds with warnings as errors, every Python block runs as
written (from the page's named setup, ``tests/docs_setups.py``), every ``jaxrisk`` command
line in it parses, and the README keeps the two commands and its size."""

import os
import shlex
import subprocess
import sys

import pytest

from tests import docs_setups
from tests.helpers import PAGES, ROOT, SETUP, blocks, command_lines, read_page

PYTHON_PAGES = [p for p in PAGES if blocks(p, "python")]


def test_readme_keeps_both_commands_and_is_short():
    text = read_page("README.md")
    assert "pip install . && jaxrisk demo --out out/" in text
    assert "pip install -e '.[test]' && ruff check . && python -m pytest" in text
    assert text.count("\n") <= 250


@pytest.mark.parametrize("page", PAGES)
def test_every_python_block_compiles_and_not_run_says_why(page):
    for i, (code, why) in enumerate(blocks(page, "python")):
        compile(code, f"{page}, block {i}", "exec")
        assert why is None or why.strip(), page
    for name in SETUP.findall(read_page(page)):
        assert callable(getattr(docs_setups, name, None)), f"{page}: no setup {name!r}"


@pytest.mark.slow
@pytest.mark.parametrize("page", PYTHON_PAGES)
def test_python_blocks_run_as_written(page, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "__docs__"}
    for name in SETUP.findall(read_page(page)):
        namespace.update(getattr(docs_setups, name)())
    for i, (code, why) in enumerate(blocks(page, "python")):
        if why is None:
            exec(compile(code, f"{page}, block {i}", "exec"), namespace)


@pytest.mark.parametrize("page", PAGES)
def test_every_jaxrisk_command_line_parses(page, capsys):
    from jaxrisk.cli import parser

    p = parser()
    for line in command_lines(page):
        try:
            p.parse_args(shlex.split(line)[1:])
        except SystemExit:
            pytest.fail(f"{page}: `{line}` does not parse: {capsys.readouterr().err}")


@pytest.mark.slow
def test_the_site_builds_with_warnings_as_errors(tmp_path):
    pytest.importorskip("mkdocs")
    out = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(tmp_path / "site")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
    )
    assert out.returncode == 0 and "WARNING" not in out.stderr, out.stderr[-4000:]
    assert os.path.isfile(tmp_path / "site" / "api" / "index.html")


def test_the_pages_include_the_readmes_text_instead_of_copying_it():
    """The install, demo and test text has one source, README.md; docs/index.md and
    getting-started include its sections (pymdownx.snippets), which all exist."""
    readme = read_page("README.md")
    for page, sections in (
        ("docs/index.md", ("intro", "demo", "tests", "python", "method")),
        ("docs/getting-started.md", ("demo", "tests")),
    ):
        text = read_page(page)
        for name in sections:
            assert f'--8<-- "README.md:{name}"' in text, (page, name)
            assert f"--8<-- [start:{name}]" in readme and f"--8<-- [end:{name}]" in readme
        assert "pip install . && jaxrisk demo" not in text, page  # included, not copied

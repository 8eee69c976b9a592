"""The documentation: the site builds with warnings as errors, every Python block runs as
written (from the page's named setup, ``tests/docs_setups.py``), every ``jaxrisk`` command
line in it parses, and the README keeps the two commands and its size."""

import os
import re
import shlex
import subprocess
import sys

import pytest

from tests import docs_setups

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DOCS = os.path.join(ROOT, "docs")
PAGES = ["README.md"] + sorted(
    os.path.join("docs", f) for f in os.listdir(DOCS) if f.endswith(".md")
)
BLOCK = re.compile(
    r"(<!-- not run: (?P<why>[^>]+) -->\s*\n)?```(?P<lang>\w*)[^\n]*\n(?P<code>.*?)```", re.S
)
SETUP = re.compile(r"<!-- setup: (\w+) -->")


def _read(page: str) -> str:
    with open(os.path.join(ROOT, page), encoding="utf-8") as f:
        return f.read()


def _blocks(page: str, lang: str) -> list[tuple[str, str | None]]:
    return [(m["code"], m["why"]) for m in BLOCK.finditer(_read(page)) if m["lang"] == lang]


PYTHON_PAGES = [p for p in PAGES if _blocks(p, "python")]


def test_readme_keeps_both_commands_and_is_short():
    text = _read("README.md")
    assert "pip install . && jaxrisk demo --out out/" in text
    assert "pip install -e '.[test]' && ruff check . && python -m pytest" in text
    assert text.count("\n") <= 250


@pytest.mark.parametrize("page", PAGES)
def test_every_python_block_compiles_and_not_run_says_why(page):
    for i, (code, why) in enumerate(_blocks(page, "python")):
        compile(code, f"{page}, block {i}", "exec")
        assert why is None or why.strip(), page
    for name in SETUP.findall(_read(page)):
        assert callable(getattr(docs_setups, name, None)), f"{page}: no setup {name!r}"


@pytest.mark.slow
@pytest.mark.parametrize("page", PYTHON_PAGES)
def test_python_blocks_run_as_written(page, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "__docs__"}
    for name in SETUP.findall(_read(page)):
        namespace.update(getattr(docs_setups, name)())
    for i, (code, why) in enumerate(_blocks(page, "python")):
        if why is None:
            exec(compile(code, f"{page}, block {i}", "exec"), namespace)


def _command_lines(page: str):
    for code, _ in _blocks(page, "bash"):
        for line in code.replace("\\\n", " ").splitlines():
            line = line.split("  #")[0].strip()
            for part in line.split("&&"):
                part = part.strip()
                if part.startswith("jaxrisk ") and not re.search(r"[\[\]|…$]|\.\.\.", part):
                    yield part


@pytest.mark.parametrize("page", PAGES)
def test_every_jaxrisk_command_line_parses(page, capsys):
    from jaxrisk.cli import parser

    p = parser()
    for line in _command_lines(page):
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

"""The package's shape: an acyclic import graph, no torch in the library, small modules,
no helper defined twice, no top-level ``train`` module installed."""

import ast
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGES = {"jaxrisk": os.path.join(ROOT, "jaxrisk"), "jaxrisk.train": os.path.join(ROOT, "train")}
MAX_LINES = 300


def modules() -> dict[str, str]:
    """Module name → file, for the library and the training side (installed as jaxrisk.train)."""
    out = {}
    for package, folder in PACKAGES.items():
        for root, dirs, files in os.walk(folder):
            dirs[:] = [d for d in dirs if d != "__pycache__" and d != "data"]
            rel = os.path.relpath(root, folder)
            parts = [] if rel == "." else rel.split(os.sep)
            if package == "jaxrisk" and parts[:1] == ["train"]:
                continue
            for name in files:
                if name.endswith(".py"):
                    stem = [] if name == "__init__.py" else [name[:-3]]
                    out[".".join([package, *parts, *stem])] = os.path.join(root, name)
    return out


def imports(name: str, path: str, known: set[str]) -> set[str]:
    """jaxrisk modules that ``name`` imports anywhere in its file (functions included)."""
    is_package = path.endswith("__init__.py")
    base = name if is_package else name.rsplit(".", 1)[0]
    found = set()
    with open(path) as f:
        tree = ast.parse(f.read())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parent = base.rsplit(".", node.level - 1)[0] if node.level > 1 else base
                module = f"{parent}.{node.module}" if node.module else parent
            else:
                module = node.module or ""
            targets = [f"{module}.{a.name}" for a in node.names] + [module]
        else:
            continue
        for target in targets:
            while target and target not in known:
                target = target.rpartition(".")[0]
            if target and target != name:
                found.add(target)
    return found


def test_import_graph_has_no_cycle():
    mods = modules()
    graph = {name: imports(name, path, set(mods)) for name, path in mods.items()}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node):
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                cycle = stack[stack.index(nxt) :] + [nxt]
                pytest.fail("import cycle: " + " → ".join(cycle))
            if nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node)
    assert len(graph) > 40 and "jaxrisk.core.score" in graph["jaxrisk.core.scorer"]


def test_no_module_over_300_lines():
    long = {}
    for name, path in modules().items():
        with open(path) as f:
            n = sum(1 for _ in f)
        if n > MAX_LINES:
            long[name] = n
    assert not long, f"modules over {MAX_LINES} lines: {long}"


def test_no_helper_defined_in_two_modules():
    entry_points = {"main", "run", "add_arguments", "add_parsers"}
    where: dict[str, list[str]] = {}
    for name, path in modules().items():
        with open(path) as f:
            tree = ast.parse(f.read())
        for node in tree.body:
            if isinstance(node, ast.FunctionDef) and node.name not in entry_points:
                where.setdefault(node.name.lstrip("_"), []).append(name)
    twice = {k: v for k, v in where.items() if len(v) > 1}
    assert not twice, f"functions defined in several modules: {twice}"


def _fresh_python(code: str) -> str:
    out = subprocess.run(
        [sys.executable, "-c", code],
        cwd="/",  # not the repository: only what is installed
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": ""},
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_library_imports_no_torch_and_writers_no_scoring_program():
    names = sorted(modules())
    code = (
        "import importlib, sys\n"
        f"for name in {names!r}:\n"
        "    if not name.endswith('__main__'):\n"
        "        importlib.import_module(name)\n"
        "print(sorted(m for m in ('torch', 'transformers') if m in sys.modules))\n"
    )
    assert _fresh_python(code).strip() == "[]"
    light = (
        "import sys, jaxrisk.io.atomic, jaxrisk.io.outputs, jaxrisk.io.keys\n"
        "print(sorted(m for m in ('jax', 'jaxrisk.core.score', 'orbax') if m in sys.modules))\n"
    )
    assert _fresh_python(light).strip() == "[]"


def test_train_installs_as_jaxrisk_train_only():
    code = (
        "import importlib.util as u, jaxrisk.train.fit as f\n"
        "print(u.find_spec('train') is None, f.__name__)\n"
    )
    assert _fresh_python(code).split() == ["True", "jaxrisk.train.fit"]

"""The package's shape: packages by concern whose imports only run downwards (the allowed
package → package imports are listed here), no module importing another's private name,
no import cycle, every module named in its package's docstring, no helper defined twice,
no torch in the library, no top-level ``train`` module installed, no import hook."""

import ast
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGES = {"jaxrisk": os.path.join(ROOT, "jaxrisk"), "jaxrisk.train": os.path.join(ROOT, "train")}

# package → the packages it may import (a layer sees only layers below it)
ALLOWED = {
    "core": set(),
    "maps": {"core"},
    "readers": {"core"},
    "writers": {"core", "maps", "readers"},
    "storage": {"core", "readers", "writers"},
    "prior": {"core", "readers", "storage", "writers"},
    "backbone": {"core", "storage", "writers"},
    "plan": {"core", "maps"},
    "world": {"core", "maps", "plan", "prior", "readers", "storage", "writers"},
    "train": {"core", "maps", "prior", "readers", "storage", "world", "writers"},
    "evaluate": {
        "core", "maps", "plan", "prior", "readers", "storage", "train", "world", "writers",
    },
    "jobs": {"core", "readers", "writers"},
    "cli": {
        "backbone", "core", "evaluate", "jobs", "maps", "plan", "prior", "readers", "storage",
        "train", "world", "writers",
    },
}  # fmt: skip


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
            # a module's own packages are imported before it: not an edge of a cycle
            if target and target != name and not name.startswith(target + "."):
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


def _package(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 2 or (len(parts) == 2 and parts[1] in ALLOWED) else None


def test_imports_run_only_downwards():
    mods = modules()
    wrong = []
    for name, path in mods.items():
        here = _package(name)
        for target in imports(name, path, set(mods)):
            there = _package(target)
            if target == "jaxrisk" and name == "jaxrisk.jobs.folder":
                continue  # the version string only
            if target == "jaxrisk._exports":
                continue  # every package's lazy re-export (stdlib only)
            if here is None or there is None:
                if here is not None:  # a layer importing the top-level API
                    wrong.append(f"{name} → {target}")
                continue
            if there != here and there not in ALLOWED[here]:
                wrong.append(f"{name} → {target}")
    assert not wrong, "imports against the layering:\n" + "\n".join(sorted(wrong))
    assert set(ALLOWED) == {_package(m) for m in mods} - {None}


def test_layers_form_an_order():
    placed: list[str] = []
    left = dict(ALLOWED)
    while left:
        ready = sorted(p for p, deps in left.items() if deps <= set(placed))
        assert ready, f"the allowed imports have a cycle among {sorted(left)}"
        placed += ready
        for p in ready:
            del left[p]


def test_no_module_imports_a_private_name_of_another():
    mods = modules()
    found = []
    for name, path in mods.items():
        with open(path) as f:
            tree = ast.parse(f.read())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.level or node.module in mods):
                for alias in node.names:
                    private = alias.name.startswith("_") and not alias.name.startswith("__")
                    own_module = f"{node.module}.{alias.name}" in mods and path.endswith(
                        "__init__.py"
                    )  # a package's own private module
                    if private and not own_module:
                        found.append(f"{name}: {node.module}.{alias.name}")
    assert not found, "private names imported from other modules: " + ", ".join(found)


def test_every_package_docstring_names_its_modules():
    mods = modules()
    missing = []
    for name, path in mods.items():
        if not path.endswith("__init__.py"):
            continue
        with open(path) as f:
            doc = ast.get_docstring(ast.parse(f.read())) or ""
        for sub in mods:
            leaf = sub.rpartition(".")[2]
            if sub.rpartition(".")[0] == name and not leaf.startswith("_") and leaf != "__main__":
                if f"``{leaf}``" not in doc and f".{leaf}`" not in doc:
                    missing.append(sub)
    assert not missing, "modules their package's docstring does not name: " + ", ".join(missing)


def test_pyproject_installs_every_package():
    import tomllib

    with open(os.path.join(ROOT, "pyproject.toml"), "rb") as f:
        listed = set(tomllib.load(f)["tool"]["setuptools"]["packages"])
    packages = {m for m, p in modules().items() if p.endswith("__init__.py")}
    assert {m for m in listed if not m.startswith("jaxrisk.data")} == packages


def test_no_helper_defined_in_two_modules():
    entry_points = {"main", "run", "add_arguments", "add_parser", "add_parsers"}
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
        "import sys, jaxrisk.writers.atomic, jaxrisk.writers.results, jaxrisk.storage.keys\n"
        "print(sorted(m for m in ('jax', 'jaxrisk.core.score', 'orbax') if m in sys.modules))\n"
    )
    assert _fresh_python(light).strip() == "[]"


def test_train_installs_as_jaxrisk_train_only():
    code = (
        "import importlib.util as u, jaxrisk.train.fit as f\n"
        "print(u.find_spec('train') is None, f.__name__)\n"
    )
    assert _fresh_python(code).split() == ["True", "jaxrisk.train.fit"]


def test_import_jaxrisk_installs_no_import_hook():
    code = (
        "import sys\n"
        "before = list(sys.meta_path), list(sys.path_hooks)\n"
        "import jaxrisk\n"
        "print((list(sys.meta_path), list(sys.path_hooks)) == before)\n"
        "import jaxrisk.core.score, jaxrisk.cli\n"
        "print(any(type(h).__module__.startswith('jaxrisk') for h in sys.meta_path))\n"
    )
    assert _fresh_python(code).split() == ["True", "False"]


def test_no_earlier_module_path_resolves():
    code = (
        "import importlib.util as u\n"
        "print(*(u.find_spec(n) is None for n in ('jaxrisk.io', 'jaxrisk._moved')))\n"
    )
    assert _fresh_python(code).split() == ["True", "True"]


def test_every_import_in_the_library_resolves():
    """Imports inside functions run only when the function does, and the benchmarks never run
    in CI: check every import of the library and the benchmarks here."""
    import importlib

    mods = modules()
    bench = os.path.join(ROOT, "benchmarks")
    scripts = {f"benchmarks.{f[:-3]}": os.path.join(bench, f) for f in os.listdir(bench)}
    broken = []
    for name, path in {**mods, **{k: v for k, v in scripts.items() if v.endswith(".py")}}.items():
        is_package = path.endswith("__init__.py")
        base = name if is_package else name.rsplit(".", 1)[0]
        with open(path) as f:
            tree = ast.parse(f.read())
        for node in ast.walk(tree):
            if not isinstance(node, ast.ImportFrom):
                continue
            if node.level:
                parent = base.rsplit(".", node.level - 1)[0] if node.level > 1 else base
                module = f"{parent}.{node.module}" if node.module else parent
            else:
                module = node.module or ""
            if module.split(".")[0] != "jaxrisk" or module.endswith("__main__"):
                continue
            try:
                target = importlib.import_module(module)
            except ImportError as err:
                broken.append(f"{name}:{node.lineno}: {module} ({err})")
                continue
            for alias in node.names:
                if not hasattr(target, alias.name) and f"{module}.{alias.name}" not in mods:
                    broken.append(f"{name}:{node.lineno}: {module}.{alias.name}")
    assert not broken, "imports that fail:\n" + "\n".join(broken)


def test_every_data_folder_is_declared_so_installs_are_quiet():
    """setuptools warns "package would be ignored" for a folder inside a package that is not
    in ``packages``: every data folder with an importable name is listed there."""
    import tomllib

    with open(os.path.join(ROOT, "pyproject.toml"), "rb") as f:
        declared = set(tomllib.load(f)["tool"]["setuptools"]["packages"])
    data = os.path.join(ROOT, "jaxrisk", "data")
    missing = []
    for here, dirs, _ in os.walk(data):
        rel = os.path.relpath(here, os.path.join(ROOT, "jaxrisk"))
        parts = ["jaxrisk", *rel.split(os.sep)]
        if all(p.isidentifier() for p in parts) and ".".join(parts) not in declared:
            missing.append(".".join(parts))
        dirs[:] = [d for d in dirs if d.isidentifier()]
    assert not missing, f"add to [tool.setuptools] packages in pyproject.toml: {missing}"


def _tests(path: str) -> dict[str, bool]:
    """Test function name → marked slow (by decorator or a module-level ``pytestmark``)."""
    with open(path) as f:
        tree = ast.parse(f.read())
    module_slow = any(
        isinstance(n, ast.Assign)
        and any(isinstance(t, ast.Name) and t.id == "pytestmark" for t in n.targets)
        and "slow" in ast.unparse(n.value)
        for n in tree.body
    )
    return {
        n.name: module_slow or any("mark.slow" in ast.unparse(d) for d in n.decorator_list)
        for n in tree.body
        if isinstance(n, ast.FunctionDef) and n.name.startswith("test_")
    }


def test_the_fast_subset_tests_every_package():
    """``-m "not slow"`` runs tests of every package: slowness is marked per test, where it
    is the test that is slow, never per file."""
    here = os.path.join(ROOT, "tests")
    packages = sorted(
        d for d in os.listdir(here) if os.path.isfile(os.path.join(here, d, "__init__.py"))
    )
    assert {"core", "maps", "plan", "backbone", "train", "cli"} <= set(packages)
    without, module_marks = [], []
    for package in packages:
        folder = os.path.join(here, package)
        fast = 0
        for name in sorted(os.listdir(folder)):
            if name.startswith("test_") and name.endswith(".py"):
                tests = _tests(os.path.join(folder, name))
                fast += sum(not slow for slow in tests.values())
                with open(os.path.join(folder, name)) as f:
                    if "\npytestmark" in f.read():
                        module_marks.append(f"{package}/{name}")
        if not fast:
            without.append(package)
    assert not without, f"test packages with no fast test: {without}"
    assert not module_marks, f"slow marked per file, not per test: {module_marks}"

"""The package's import structure (docs/architecture.md, "Rules the layout keeps", imports): no cycles,
no private names across modules, function-level imports only where a heavy or optional dependency is
put off until it is needed, and ``import herringbone`` without Taichi."""

from __future__ import annotations

import ast
import random
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# Third-party packages whose import costs seconds, starts a runtime or is needed by one command only:
# imported where they are used. Everything else (numpy, scipy, pandas, pyarrow, yaml, the standard
# library, the package's own light modules) is imported at the top of a module.
HEAVY = {"taichi", "matplotlib", "rerun", "rerun_cli", "dask", "distributed", "optuna", "viser", "numba", "jax",
         "playwright"}


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    parts = ["herringbone"] + parts[1:] if parts[0] == "engine" else ["herringbone", "viewer"] + parts[1:]
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


FILES = sorted((ROOT / "engine").rglob("*.py")) + sorted((ROOT / "viewer").rglob("*.py"))
MODULES = {module_name(p): p for p in FILES}


def _imported(node) -> list[str]:
    """Module names an import statement names (for ``from a import b`` both a and a.b, the latter
    only if it is a module of the package)."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    if node.level or not node.module:
        return []
    out = [node.module]
    out += [f"{node.module}.{a.name}" for a in node.names if f"{node.module}.{a.name}" in MODULES]
    return out


def _scan():
    """(module-level imports, function-level imports) per module, as {module: set of names}."""
    top, inner = {}, {}
    for mod, path in MODULES.items():
        tree = ast.parse(path.read_text())
        t, f = set(), []
        function_nodes = set()
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                for sub in ast.walk(node):
                    if isinstance(sub, (ast.Import, ast.ImportFrom)):
                        function_nodes.add(id(sub))
                        f.append((sub.lineno, _imported(sub), sub))
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)) and id(node) not in function_nodes:
                t.update(_imported(node))
        top[mod], inner[mod] = t, f
    return top, inner


TOP, INNER = _scan()


def _heavy_modules() -> set[str]:
    """Package modules that import a HEAVY package at module level, directly or through each other."""
    heavy = {m for m, deps in TOP.items() if any(d.split(".")[0] in HEAVY for d in deps)}
    changed = True
    while changed:
        changed = False
        for m, deps in TOP.items():
            if m not in heavy and any(d in heavy for d in deps):
                heavy.add(m)
                changed = True
    return heavy


def test_no_import_cycles_between_the_packages_modules():
    """The module-level import graph of herringbone is acyclic (a reader can order the modules from
    the parameters up to the sinks)."""
    graph = {m: {d for d in deps if d in MODULES and d != m} for m, deps in TOP.items()}
    # a package's __init__ importing its own modules is not a cycle of the layers
    state, cycles = {}, []

    def visit(m, stack):
        state[m] = 1
        for d in sorted(graph[m]):
            if d.startswith(m + ".") or m.startswith(d + ".") and MODULES[d].name == "__init__.py":
                continue
            if state.get(d) == 1:
                cycles.append(stack[stack.index(d):] + [d] if d in stack else [m, d])
            elif not state.get(d):
                visit(d, stack + [d])
        state[m] = 2

    for m in sorted(graph):
        if not state.get(m):
            visit(m, [m])
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_function_level_imports_only_defer_heavy_dependencies():
    """Every import inside a function names a heavy or optional dependency (HEAVY) or a package module
    that imports one at module level; the rest are at the top of their module, where a reader looks."""
    heavy = _heavy_modules()
    bad = []
    for mod, items in INNER.items():
        for lineno, names, _node in items:
            ok = all(n.split(".")[0] in HEAVY or n in heavy for n in names)
            if not ok:
                bad.append(f"{MODULES[mod].relative_to(ROOT)}:{lineno} {', '.join(names)}")
    assert not bad, "function-level imports of light modules:\n" + "\n".join(bad)


def test_no_private_name_is_imported_across_modules():
    """No module imports an underscored name of another module (what a module shares, it names)."""
    bad = []
    for path in MODULES.values():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("herringbone"):
                bad += [f"{path.relative_to(ROOT)}:{node.lineno} {node.module}.{a.name}" for a in node.names
                        if a.name.startswith("_") and not a.name.startswith("__")]
    assert not bad, "\n".join(bad)


def test_import_herringbone_loads_no_taichi_and_every_module_imports_in_any_order():
    """``import herringbone`` leaves Taichi unloaded (it is loaded when a kernel is first needed), and
    the modules import in a shuffled order in a fresh interpreter (no hidden order dependence)."""
    order = sorted(MODULES)
    random.Random(7).shuffle(order)
    code = ("import sys, importlib\n"
            "import herringbone\n"
            "assert 'taichi' not in sys.modules, 'import herringbone loaded taichi'\n"
            f"for m in {order!r}:\n"
            "    importlib.import_module(m)\n"
            "print('ok')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and out.stdout.strip().splitlines()[-1] == "ok", out.stderr[-2000:]


@pytest.mark.parametrize("module", ["herringbone.cli", "herringbone.study.cli", "herringbone.viewer.cli"])
def test_command_modules_import_without_taichi(module):
    """The command-line modules parse arguments before any kernel is needed: importing them loads no
    Taichi (``herringbone --help`` stays quick)."""
    code = f"import sys, {module}\nprint('taichi' in sys.modules)\n"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "False"

"""The core's import graph, read from the source (ast), never by importing it: no cycle among the
climbopt modules (module-level and function-level imports alike), and no import of the built-in
plugins (climbopt_plugins) by name anywhere in climbopt/.

Left out of the graph: imports under ``if TYPE_CHECKING:`` (never run), and imports of a module's
own ancestor packages (``from climbopt import __version__`` in climbopt.cli): Python has begun
importing every ancestor package before the module itself, so such an import starts no module
code. The facade's lazy imports (climbopt/__init__.py's ``morphology``, ``run``, ...) are edges
like any other."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CORE = ROOT / "climbopt"
PLUGINS = "climbopt_plugins"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(CORE.rglob("*.py"))}


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING"
            or isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST):
    """Every Import / ImportFrom node that runs (any depth), skipping TYPE_CHECKING blocks."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            stack.extend(node.orelse)
            continue
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        stack.extend(ast.iter_child_nodes(node))


def _targets(node, here: str, is_pkg: bool, known) -> list[str]:
    """The modules an import names: ``import a.b`` -> a.b; ``from a import b`` -> a.b when that
    is a module, else a (the package's own __init__); relative imports resolved."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    base = node.module or ""
    if node.level:
        pkg = here.split(".") if is_pkg else here.split(".")[:-1]
        pkg = pkg[:len(pkg) - (node.level - 1)]
        base = ".".join(pkg + ([base] if base else []))
    out = []
    for a in node.names:
        sub = f"{base}.{a.name}"
        out.append(sub if sub in known else base)
    return out


def import_graph(modules: dict[str, Path]) -> tuple[dict[str, set[str]], dict[str, list[str]]]:
    """(climbopt-internal edges, {module: [external top-level names it imports]})."""
    graph: dict[str, set[str]] = {m: set() for m in modules}
    external: dict[str, list[str]] = {m: [] for m in modules}
    for mod, path in modules.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        is_pkg = path.name == "__init__.py"
        for node in _imports(tree):
            for target in _targets(node, mod, is_pkg, modules):
                if target in modules:
                    if not (mod == target or mod.startswith(target + ".")):
                        graph[mod].add(target)
                else:
                    external[mod].append(target)
        for call in ast.walk(tree):  # importlib.import_module("x") / __import__("x")
            if (isinstance(call, ast.Call) and call.args
                    and isinstance(call.args[0], ast.Constant)
                    and isinstance(call.args[0].value, str)
                    and (isinstance(call.func, ast.Attribute)
                         and call.func.attr == "import_module"
                         or isinstance(call.func, ast.Name)
                         and call.func.id in ("__import__", "import_module"))):
                external[mod].append(call.args[0].value)
    return graph, external


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle as [a, b, ..., a], or None (iterative depth-first search, sorted order)."""
    WHITE, GREY, BLACK = 0, 1, 2
    colour = dict.fromkeys(graph, WHITE)
    for start in sorted(graph):
        if colour[start] != WHITE:
            continue
        path, iters = [start], [iter(sorted(graph[start]))]
        colour[start] = GREY
        while iters:
            nxt = next(iters[-1], None)
            if nxt is None:
                colour[path.pop()] = BLACK
                iters.pop()
            elif colour.get(nxt, BLACK) == GREY:
                return path[path.index(nxt):] + [nxt]
            elif colour.get(nxt) == WHITE:
                colour[nxt] = GREY
                path.append(nxt)
                iters.append(iter(sorted(graph[nxt])))
    return None


@pytest.fixture(scope="module")
def graph():
    return import_graph(_modules())


def test_the_graph_reader_sees_the_core():
    mods = _modules()
    assert {"climbopt", "climbopt.cli", "climbopt.nlp.guess", "climbopt.problem.spec"} <= set(mods)
    g, _ = import_graph(mods)
    # module-level and function-level imports (climbopt.morphology imports inside a function)
    assert "climbopt.plugin.hookspecs" in g["climbopt"]
    assert "climbopt.plugin.registry" in g["climbopt"]
    assert sum(len(v) for v in g.values()) > 50


def test_cycle_finder_on_small_graphs():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None
    assert find_cycle({"a": {"b", "c"}, "b": {"d"}, "c": {"d"}, "d": set()}) is None
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"x": {"a"}, "a": {"b"}, "b": {"a"}}) == ["a", "b", "a"]
    assert find_cycle({"a": {"a"}}) == ["a", "a"]


def test_relative_and_from_imports_resolve(tmp_path):
    pkg = tmp_path / "climbopt"
    (pkg / "sub").mkdir(parents=True)
    files = {"__init__.py": "from climbopt.sub import b\n",
             "sub/__init__.py": "from . import a\nfrom .a import thing\n",
             "sub/a.py": "def f():\n    from ..sub import b\n",
             "sub/b.py": "import climbopt.sub.a\nimport climbopt\nfrom climbopt import sub\n"
                         "from typing import TYPE_CHECKING\n"
                         "if TYPE_CHECKING:\n    from climbopt import c\n",
             "c.py": ""}
    for name, text in files.items():
        (pkg / name).write_text(text)
    mods = {_module_name_in(tmp_path, p): p for p in pkg.rglob("*.py")}
    g, ext = import_graph(mods)
    assert g["climbopt"] == {"climbopt.sub.b"}
    assert g["climbopt.sub"] == {"climbopt.sub.a"}
    assert g["climbopt.sub.a"] == {"climbopt.sub.b"}
    # ancestors (climbopt, climbopt.sub) and the TYPE_CHECKING import are left out
    assert g["climbopt.sub.b"] == {"climbopt.sub.a"}
    assert g["climbopt.c"] == set()
    assert ext["climbopt.sub.b"] == ["typing"]
    cycle = find_cycle(g)
    assert cycle[0] == cycle[-1] and sorted(cycle[1:]) == ["climbopt.sub.a", "climbopt.sub.b"]


def _module_name_in(root: Path, path: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def test_core_never_imports_the_builtin_plugins(graph):
    _, external = graph
    bad = {m: sorted({t for t in ts if t.split(".")[0] == PLUGINS})
           for m, ts in external.items()}
    bad = {m: ts for m, ts in bad.items() if ts}
    assert not bad, f"climbopt/ imports the built-in plugins by name: {bad}"


def test_import_graph_has_no_cycle(graph):
    g, _ = graph
    cycle = find_cycle(g)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)

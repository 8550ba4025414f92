"""The import graph of wbc, tasks and robots: no cycles, and imports point one way
(``wbc`` ← ``robots``, ``wbc`` ← ``tasks``; see README.md, Layout).

The graph is read from the source with :mod:`ast`, so nothing is imported and
an import hidden in a function body (a "lazy" import that only defers a cycle)
counts like one at the top of the module; imports under ``if TYPE_CHECKING:``
(annotations only, never executed) do not.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("wbc", "tasks", "robots")



def module_files(root: Path, packages=PACKAGES) -> dict[str, Path]:
    """Dotted module name → file, for every ``.py`` file of ``packages`` under ``root``."""
    out = {}
    for pkg in packages:
        for path in sorted((root / pkg).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST):
    """Import nodes anywhere in ``tree`` except the bodies of ``if TYPE_CHECKING:``."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.If) and _is_type_checking(node):
            stack.extend(node.orelse)
            continue
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        stack.extend(ast.iter_child_nodes(node))


def import_graph(root: Path, packages=PACKAGES) -> dict[str, set[str]]:
    """Module → the modules of ``packages`` it imports (``from p import m`` names module ``p.m`` if it
    exists, else ``p`` itself)."""
    files = module_files(root, packages)
    graph: dict[str, set[str]] = {}
    for name, path in files.items():
        is_pkg = path.name == "__init__.py"
        here = name.split(".") if is_pkg else name.split(".")[:-1]
        edges = set()
        for node in _imports(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                base = here[: len(here) - node.level + 1] if node.level else []
                mod = ".".join(base + ([node.module] if node.module else []))
                targets = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in files else mod for a in node.names]
            for t in targets:
                while t and t not in files:  # "import wbc.promp.io" names wbc.promp.io; "numpy" none
                    t = t.rpartition(".")[0]
                if t and t != name:
                    edges.add(t)
        graph[name] = edges
    return graph


def cycles(graph: dict[str, set[str]]) -> list[set[str]]:
    """The strongly connected components with more than one module (Tarjan), sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[set[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(comp)

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(out, key=sorted)


def test_the_graph_reader_finds_a_lazy_cycle(tmp_path):
    """The reader itself: a cycle through an import in a function body is found, one under
    TYPE_CHECKING is not."""
    pkg = tmp_path / "wbc"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("from .a import f\n")
    (pkg / "a.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .c import C\n"
                              "def f():\n    from . import b\n    return b\n")
    (pkg / "b.py").write_text("import wbc.a\n")
    (pkg / "c.py").write_text("from .a import f\n")
    assert cycles(import_graph(tmp_path, ("wbc",))) == [{"wbc.a", "wbc.b"}]


def test_no_import_cycles():
    assert cycles(import_graph(ROOT)) == []


def test_imports_point_one_way():
    """wbc imports none of the other packages; tasks and robots do not import each other."""
    allowed = {"wbc": {"wbc"}, "tasks": {"wbc", "tasks"}, "robots": {"wbc", "robots"}}
    graph = import_graph(ROOT)
    wrong = sorted((m, t) for m, ts in graph.items() for t in ts
                   if t.split(".")[0] not in allowed[m.split(".")[0]])
    assert wrong == []

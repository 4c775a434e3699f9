"""The package's import graph is acyclic, imports inside functions and type-only ones included.

A cycle held together by an import inside a function works until someone moves that import
to the top; a newcomer reading either module cannot tell which way the layers go. Every
``import`` and ``from ... import`` in ``src/pedloc`` counts: top level, inside functions,
under ``TYPE_CHECKING``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = "pedloc"


def module_name(path: Path, src: Path) -> str:
    """The dotted name of a module file under `src` (a package is its ``__init__``)."""
    parts = list(path.relative_to(src).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def import_graph(root: Path = SRC / PACKAGE, src: Path = SRC) -> dict[str, set[str]]:
    """Each module of the package, with the package's modules it imports anywhere in it.

    ``from X import Y`` names the module ``X.Y`` when that is a module, else ``X``; an
    import names only the module it names, not its parent packages.
    """
    files = {module_name(p, src): p for p in sorted(root.rglob("*.py"))}
    graph: dict[str, set[str]] = {}
    for name, path in files.items():
        is_package = path.name == "__init__.py"
        targets: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
            if isinstance(node, ast.Import):
                targets.update(alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    anchor = name.split(".") if is_package else name.split(".")[:-1]
                    anchor = anchor[: len(anchor) - (node.level - 1)]
                    base = ".".join(anchor + ([node.module] if node.module else []))
                else:
                    base = node.module or ""
                for alias in node.names:
                    sub = f"{base}.{alias.name}"
                    targets.add(sub if sub in files else base)
        graph[name] = {t for t in targets if t in files and t != name}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of `graph` as a list of modules (first repeated last), or None."""
    state: dict[str, int] = {}  # 1 on the current path, 2 finished
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                return [*path[path.index(nxt):], nxt]
            if nxt not in state and (cycle := visit(nxt)) is not None:
                return cycle
        path.pop()
        state[node] = 2
        return None

    for start in sorted(graph):
        if start not in state and (cycle := visit(start)) is not None:
            return cycle
    return None


def test_the_package_has_no_import_cycle():
    graph = import_graph()
    assert "pedloc.cli" in graph
    assert "pedloc.solvers.fused.method" in graph
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


@pytest.mark.parametrize(
    ("source", "expected"),
    [
        ("from . import b\n", {"pkg.b"}),
        ("def f():\n    from .b import thing\n", {"pkg.b"}),
        ("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import pkg.b\n", {"pkg.b"}),
        ("from .. import c\n", set()),  # above the package: not one of its modules
        ("import os\n", set()),
    ],
)
def test_the_graph_sees_every_kind_of_import(tmp_path, source, expected):
    root = tmp_path / "pkg"
    root.mkdir()
    (root / "__init__.py").write_text("")
    (root / "a.py").write_text(source)
    (root / "b.py").write_text("")
    graph = import_graph(root, tmp_path)
    assert graph["pkg.a"] == expected


def test_a_cycle_through_a_function_level_import_is_found(tmp_path):
    root = tmp_path / "pkg"
    root.mkdir()
    (root / "__init__.py").write_text("")
    (root / "a.py").write_text("from .b import g\n")
    (root / "b.py").write_text("def g():\n    from . import a\n")
    cycle = find_cycle(import_graph(root, tmp_path))
    assert cycle is not None
    assert set(cycle) == {"pkg.a", "pkg.b"}


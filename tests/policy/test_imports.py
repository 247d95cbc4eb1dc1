"""The policy package imports without a circle: no module of langpolicy.policy reaches
itself through the imports of others, counting every import statement (those under
TYPE_CHECKING too), and none imports inside a function to dodge one."""

from __future__ import annotations

import ast
from pathlib import Path

import langpolicy.policy

ROOT = Path(langpolicy.policy.__file__).parent
PACKAGE = "langpolicy.policy"


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    parts = parts[:-1] if parts[-1] == "__init__" else parts
    return ".".join((PACKAGE, *parts))


def graph(sources: dict[str, str]) -> dict[str, set[str]]:
    """Module -> the modules of `sources` its import statements name (a name imported from
    a package counts as its submodule where there is one)."""
    edges: dict[str, set[str]] = {m: set() for m in sources}
    for module, source in sources.items():
        for node in ast.walk(ast.parse(source)):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            edges[module] |= {n for n in names if n in sources and n != module}
    return edges


def cycle(edges: dict[str, set[str]]) -> list[str]:
    """One import circle as a list of modules, or []."""
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(m: str) -> list[str]:
        state[m] = 1
        path.append(m)
        for n in sorted(edges[m]):
            if state.get(n) == 1:
                return [*path[path.index(n) :], n]
            if n not in state and (found := visit(n)):
                return found
        state[m] = 2
        path.pop()
        return []

    for m in sorted(edges):
        if m not in state and (found := visit(m)):
            return found
    return []


def _sources() -> dict[str, str]:
    return {_module_name(p): p.read_text() for p in sorted(ROOT.rglob("*.py"))}


def test_the_checker_finds_a_circle_and_passes_a_chain() -> None:
    a, b, c = (f"{PACKAGE}.{n}" for n in "abc")
    circle = {a: f"from {b} import x", b: f"import {c}", c: "from langpolicy.policy import a"}
    assert cycle(graph(circle)) == [a, b, c, a]
    chain = {a: f"from {b} import x", b: f"import {c}", c: "import numpy"}
    assert cycle(graph(chain)) == []


def test_the_policy_package_has_no_import_circle() -> None:
    sources = _sources()
    assert f"{PACKAGE}.model" in sources and f"{PACKAGE}.variants.registry" in sources
    assert cycle(graph(sources)) == []


def test_no_policy_module_imports_inside_a_function() -> None:
    late = [
        f"{module}:{node.lineno}"
        for module, source in _sources().items()
        for fn in ast.walk(ast.parse(source))
        if isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef)
        for node in ast.walk(fn)
        if isinstance(node, ast.Import | ast.ImportFrom)
    ]
    assert late == []

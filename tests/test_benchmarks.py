"""Every JSON a benchmark script writes carries the provenance: each json.dumps in
benchmarks/ serializes langpolicy.provenance.stamped(...) (directly or through a name
bound to it)."""

from __future__ import annotations

import ast
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


def _is_stamped(node: ast.expr, stamped_names: set[str]) -> bool:
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
        return node.func.id == "stamped"
    return isinstance(node, ast.Name) and node.id in stamped_names


def unstamped_dumps(source: str) -> list[int]:
    """Line numbers of json.dumps calls whose payload is not stamped(...)."""
    tree = ast.parse(source)
    names = {
        t.id
        for n in ast.walk(tree)
        if isinstance(n, ast.Assign) and _is_stamped(n.value, set())
        for t in n.targets
        if isinstance(t, ast.Name)
    }
    return [
        n.lineno
        for n in ast.walk(tree)
        if isinstance(n, ast.Call)
        and isinstance(n.func, ast.Attribute)
        and n.func.attr == "dumps"
        and isinstance(n.func.value, ast.Name)
        and n.func.value.id == "json"
        and not (n.args and _is_stamped(n.args[0], names))
    ]


def test_the_check_tells_stamped_from_unstamped_payloads() -> None:
    assert unstamped_dumps("import json\njson.dumps({'a': 1})\n") == [2]
    assert unstamped_dumps("json.dumps(stamped(rows))\np = stamped(r)\njson.dumps(p)\n") == []


def test_every_benchmark_json_is_stamped() -> None:
    scripts = sorted(BENCHMARKS.glob("*.py"))
    writers = [p for p in scripts if "json.dumps" in p.read_text()]
    assert len(writers) >= 10  # the checker saw the scripts
    bad = {p.name: unstamped_dumps(p.read_text()) for p in writers}
    assert {k: v for k, v in bad.items() if v} == {}

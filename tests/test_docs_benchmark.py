"""docs/benchmark.md's random-policy loop runs as written and prints the seed's sentence."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

from langpolicy.evaluate.runner import generated_texts
from langpolicy.sim.scene import sample_scene

DOC = Path(__file__).resolve().parents[1] / "docs" / "benchmark.md"


def _block(after: str) -> str:
    text = DOC.read_text()
    start = text.index(after)
    match = re.search(r"```python\n(.*?)```", text[start:], re.S)
    assert match is not None, f"no python block after {after!r}"
    return match.group(1)


def test_the_random_policy_loop_runs_as_written() -> None:
    code = _block("A random policy on the sequential task")
    assert 8 <= len([x for x in code.splitlines() if x.strip()]) <= 16  # "about ten lines"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, str(DOC), "exec"), {})
    lines = out.getvalue().splitlines()
    assert lines[0] == generated_texts(sample_scene(1_000_000))[0]
    assert re.fullmatch(r"reward \d+\.\d+, status (ok|timeout|blowup)", lines[-1]), lines[-1]

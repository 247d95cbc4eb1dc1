"""The provenance dict: every key present with its type, the checkout's commit read by git,
the torch threads only where torch is loaded, and stamped() on the benchmarks' two shapes."""

from __future__ import annotations

import datetime
import subprocess
import sys
from pathlib import Path

import pytest

import langpolicy
from langpolicy import provenance as P

ROOT = Path(__file__).resolve().parents[1]


def test_every_field_is_there_with_its_type() -> None:
    p = P.provenance()
    assert p["langpolicy"] == langpolicy.__version__
    for key in ("python", "torch", "mujoco", "numpy", "cpu", "platform"):
        assert isinstance(p[key], str) and p[key], key
    assert p["python"] == ".".join(map(str, sys.version_info[:3]))
    assert isinstance(p["cpu_count"], int) and p["cpu_count"] >= 1
    when = datetime.datetime.strptime(p["date"], "%Y-%m-%dT%H:%M:%SZ")
    assert abs(datetime.datetime.now(datetime.UTC).replace(tzinfo=None) - when).days == 0


def test_threads_are_torchs_once_loaded() -> None:
    import torch

    torch_threads = torch.get_num_threads()
    assert P.provenance()["threads"] == torch_threads


def test_threads_are_none_where_torch_was_never_loaded() -> None:
    code = "import json, langpolicy.provenance as P; print(json.dumps(P.provenance()))"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert '"threads": null' in out and '"torch": "' in out


def test_the_git_commit_is_the_checkouts() -> None:
    if not (ROOT / ".git").exists():
        pytest.fail("the tests run from a git checkout (scripts/test.sh); this one has none")
    head = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True, check=True
    ).stdout.strip()
    git = P.provenance()["git"]
    if Path(langpolicy.__file__).resolve().parents[2] != ROOT:
        pytest.fail(f"langpolicy is imported from {langpolicy.__file__}, not this checkout")
    assert git["commit"] == head and isinstance(git["dirty"], bool)


def test_outside_a_checkout_there_is_no_git(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    fake = tmp_path / "site-packages" / "langpolicy" / "__init__.py"
    fake.parent.mkdir(parents=True)
    fake.touch()
    monkeypatch.setattr(langpolicy, "__file__", str(fake))
    assert P.provenance()["git"] is None


def test_stamped_adds_provenance_beside_a_dict_and_wraps_a_list() -> None:
    d = P.stamped({"rate": 0.5})
    assert d["rate"] == 0.5 and d["provenance"]["langpolicy"] == langpolicy.__version__
    rows = P.stamped([{"a": 1}, {"a": 2}])
    assert rows["rows"] == [{"a": 1}, {"a": 2}] and set(rows) == {"rows", "provenance"}

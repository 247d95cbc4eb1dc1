"""pyproject.toml and constraints.txt agree: every dependency is a range with a lower bound
(no exact pin a user's environment would have to replace), the tested set in
constraints.txt pins each of them at a version inside its range, that set is what this
environment runs, and scripts/setup.sh installs with it."""

from __future__ import annotations

import re
import tomllib
from importlib import metadata
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]
CORE = ("torch", "mujoco", "gymnasium")


def _requirements() -> list[Requirement]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = [r for group in project["optional-dependencies"].values() for r in group]
    return [Requirement(r) for r in [*project["dependencies"], *extras]]


def pins(text: str) -> dict[str, Version]:
    """name -> version of every `name==version` line (comments and blanks skipped)."""
    out = {}
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, _, version = line.partition("==")
            assert version, f"constraints.txt: {line!r} is not name==version"
            out[canonicalize_name(name)] = Version(version)
    return out


def test_pins_reads_name_version_lines_and_refuses_others() -> None:
    assert pins("# c\nTorch==2.13.0\n\nnumpy==2.4.6  # x\n") == {
        "torch": Version("2.13.0"),
        "numpy": Version("2.4.6"),
    }
    with pytest.raises(AssertionError, match="not name==version"):
        pins("torch>=2\n")


def test_every_dependency_is_a_range_with_a_lower_bound() -> None:
    for req in _requirements():
        ops = {s.operator for s in req.specifier}
        assert ">=" in ops and "==" not in ops, f"{req}: want a range 'name>=low,<high'"


def test_the_tested_set_satisfies_every_range() -> None:
    pinned = pins((ROOT / "constraints.txt").read_text())
    for req in _requirements():
        version = pinned.get(canonicalize_name(req.name))
        assert version is not None, f"constraints.txt pins no {req.name}"
        assert req.specifier.contains(version, prereleases=True), f"{req.name}=={version}"
    assert {n: str(pinned[n]) for n in CORE} == {
        "torch": "2.13.0",
        "mujoco": "4.0.1",
        "gymnasium": "1.4.0",
    }


def test_this_environment_runs_the_tested_set() -> None:
    pinned = pins((ROOT / "constraints.txt").read_text())
    for req in _requirements():
        installed = Version(metadata.version(req.name))
        # torch's local label (+cpu) is the build, not the release
        assert Version(installed.public) == pinned[canonicalize_name(req.name)], req.name


def test_setup_installs_with_the_constraints() -> None:
    setup = (ROOT / "scripts/setup.sh").read_text()
    assert re.search(r'pip install -q -c constraints\.txt -e "\.\[dev[a-z,]*\]"', setup)

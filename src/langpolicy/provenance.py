"""Provenance: what made a result (versions, git commit, CPU, threads, date), one dict
written beside every dataset manifest, checkpoint header, metrics.json and benchmark JSON.

Results on one machine repeat exactly; on another CPU they can move (docs/benchmark.md,
"Reproducibility across CPUs"), so a figure without its machine cannot be compared."""

from __future__ import annotations

import datetime
import os
import platform
import subprocess
import sys
from functools import cache
from importlib import metadata
from pathlib import Path
from typing import Any, Final

import langpolicy

PACKAGES: Final[tuple[str, ...]] = ("torch", "mujoco", "numpy")
"""The libraries whose arithmetic a result depends on; their versions are recorded."""
KEY: Final[str] = "provenance"
"""The key under which JSON files and checkpoint headers hold it."""


def provenance() -> dict[str, Any]:
    """{"langpolicy", "git", "python", "torch", "mujoco", "numpy", "cpu", "cpu_count",
    "threads", "platform", "date"}: `git` is {"commit", "dirty"} when langpolicy runs from a
    git checkout, else None; `threads` is torch.get_num_threads() where torch is loaded
    (None in a process that never loaded it, such as dataset generation); `date` is UTC.

    >>> p = provenance()
    >>> sorted(p) == sorted(["langpolicy", "git", "python", "torch", "mujoco", "numpy", "cpu",
    ...     "cpu_count", "threads", "platform", "date"])
    True
    """
    torch = sys.modules.get("torch")
    return {
        **_static(),
        "git": _git(),
        "threads": int(torch.get_num_threads()) if torch is not None else None,
        "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
    }


def stamped(payload: dict[str, Any] | list[Any]) -> dict[str, Any]:
    """A JSON payload with the provenance beside it: a dict gets a "provenance" key, a list
    becomes {"provenance": ..., "rows": list} (the benchmarks' files)."""
    if isinstance(payload, list):
        return {KEY: provenance(), "rows": payload}
    return {**payload, KEY: provenance()}


@cache
def _static() -> dict[str, Any]:
    """What cannot change while the process runs."""
    versions: dict[str, str | None] = {}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return {
        "langpolicy": langpolicy.__version__,
        "python": platform.python_version(),
        **versions,
        "cpu": cpu_model(),
        "cpu_count": os.cpu_count(),
        "platform": platform.platform(),
    }


def cpu_model() -> str:
    """The CPU's model name (Linux /proc/cpuinfo), else what platform says."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _git() -> dict[str, Any] | None:
    """{"commit", "dirty"} of the checkout langpolicy is imported from, None outside one
    (an installed wheel) or without git; only tracked files count as dirty."""
    package = Path(langpolicy.__file__).resolve().parent
    root = package.parent.parent  # src/langpolicy -> the checkout
    if not (root / "pyproject.toml").is_file() or not (root / ".git").exists():
        return None
    try:
        commit = _run_git(root, "rev-parse", "HEAD")
        changes = _run_git(root, "status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": commit, "dirty": bool(changes)}


def _run_git(root: Path, *args: str) -> str:
    done = subprocess.run(
        ["git", "-C", str(root), *args], capture_output=True, text=True, check=True, timeout=10
    )
    return done.stdout.strip()

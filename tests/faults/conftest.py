"""Fault injection for real: the commands run as processes, under a file-size limit
(RLIMIT_FSIZE: writes fail with EFBIG, as on a full disk), interrupted with SIGINT, killed
with SIGKILL, on files overwritten with random bytes or with one bit flipped."""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
import time
import uuid
from collections.abc import Callable
from pathlib import Path

import pytest

from langpolicy.policy.checkpoint import save_policy
from policy.conftest import make_policy

TAG = "LANGPOLICY_FAULT_TAG"


def _env(tag: str) -> dict[str, str]:
    return {**os.environ, "MUJOCO_GL": "egl", TAG: tag, "PYTHONWARNINGS": "ignore"}


def _limit(fsize: int | None) -> Callable[[], None] | None:
    if fsize is None:
        return None

    def apply() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))

    return apply


def cli(
    *args: str, cwd: Path, fsize: int | None = None, timeout: float = 120, tag: str = ""
) -> subprocess.CompletedProcess[str]:
    """`langpolicy ARGS` as a process (file size limited to `fsize` bytes if given)."""
    return subprocess.run(
        [sys.executable, "-m", "langpolicy.cli", *args],
        cwd=cwd,
        env=_env(tag or uuid.uuid4().hex),
        preexec_fn=_limit(fsize),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def start(*args: str, cwd: Path, tag: str = "") -> subprocess.Popen[str]:
    """`langpolicy ARGS` started in its own process group (as a terminal's job)."""
    return subprocess.Popen(
        [sys.executable, "-m", "langpolicy.cli", *args],
        cwd=cwd,
        env=_env(tag or uuid.uuid4().hex),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def ctrl_c(proc: subprocess.Popen[str], timeout: float = 60) -> tuple[int, str]:
    """SIGINT to the whole process group, as Ctrl-C in a terminal; (exit status, stderr)."""
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=timeout)
    return proc.returncode, err


def wait_for(check: Callable[[], bool], timeout: float = 90, what: str = "") -> None:
    deadline = time.monotonic() + timeout
    while not check():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.1)


def tagged(tag: str) -> list[int]:
    """Processes still alive whose environment carries `tag` (orphaned workers)."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == os.getpid():
            continue
        try:
            if f"{TAG}={tag}".encode() in (d / "environ").read_bytes():
                out.append(int(d.name))
        except OSError:
            continue
    return out


def lines_of(stderr: str) -> list[str]:
    """stderr without the progress bar's redraws."""
    return [ln for ln in stderr.replace("\r", "\n").splitlines() if ln.strip() and "it/s" not in ln]


def assert_clean(stderr: str, rc: int, want: int = 2) -> str:
    """Exit status `want`, no traceback, and one message line from langpolicy; returns it."""
    assert "Traceback" not in stderr, stderr
    assert rc == want, stderr
    msgs = [ln for ln in lines_of(stderr) if ln.startswith("langpolicy ")]
    assert len(msgs) == 1, stderr
    return msgs[0]


@pytest.fixture(scope="session")
def tiny_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("model") / "tiny.safetensors"
    save_policy(make_policy(), path, {"max_pick_steps": 4, "max_pour_steps": 4})
    return path

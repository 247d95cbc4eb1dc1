"""The built wheel works on its own: built from a copy of the sources, installed with
--no-deps into a fresh venv that sees the current environment's dependencies (a .pth file,
so nothing is downloaded), it reports its version, generates one demonstration, trains one
step with the compiled GRU (its C source read from the wheel's package data, no fallback
warning) and runs one sentence, all with MUJOCO_GL unset and no PYTHONPATH."""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _sh(cmd: list[str], cwd: Path, env: dict[str, str]) -> str:
    done = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, check=False)
    assert done.returncode == 0, f"{cmd} failed:\n{done.stdout}\n{done.stderr}"
    return done.stdout + done.stderr


def _build_wheel(tmp: Path) -> Path:
    src = tmp / "src-copy"  # built from a copy: setuptools leaves build/ and egg-info behind
    shutil.copytree(
        ROOT / "src", src / "src", ignore=shutil.ignore_patterns("__pycache__", "*.egg-info")
    )
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    # setuptools at hand: build with it (nothing fetched); else pip fetches it to build
    flags = ["--no-build-isolation"] if importlib.util.find_spec("setuptools") else []
    cmd = [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", *flags, "-w", "dist", "."]
    _sh(cmd, src, dict(os.environ))
    (wheel,) = (src / "dist").glob("langpolicy-*.whl")
    return wheel


def _venv_over_current(tmp: Path) -> Path:
    """A venv without pip whose site-packages ends with this interpreter's (a .pth of plain
    paths: the .pth files in those, such as an editable langpolicy's, are not run)."""
    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    site = subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True, text=True, check=True,
    ).stdout.strip()  # fmt: skip
    paths = dict.fromkeys(sysconfig.get_paths()[k] for k in ("purelib", "platlib"))
    (Path(site) / "_deps.pth").write_text("".join(f"{p}\n" for p in paths))
    return venv


def test_the_wheel_installs_trains_and_runs(tmp_path: Path) -> None:
    wheel = _build_wheel(tmp_path)
    venv = _venv_over_current(tmp_path)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "MUJOCO_GL")}
    env["LANGPOLICY_CACHE_DIR"] = os.environ.get(
        "LANGPOLICY_CACHE_DIR", str(Path.home() / ".cache" / "langpolicy")
    )
    pip = [sys.executable, "-m", "pip", "--python", str(venv / "bin" / "python")]
    _sh([*pip, "install", "-q", "--no-deps", "--no-index", str(wheel)], tmp_path, env)
    lp = str(venv / "bin" / "langpolicy")
    where = _sh(
        [str(venv / "bin" / "python"), "-c", "import langpolicy; print(langpolicy.__file__)"],
        tmp_path,
        env,
    )
    assert where.strip().startswith(str(venv)), where
    assert _sh([lp, "--version"], tmp_path, env).strip() == "langpolicy 0.1.0"

    _sh(
        [lp, "generate", "--out", "ds", "--episodes", "1", "--seed", "157", "--workers", "1"],
        tmp_path,
        env,
    )
    train = [lp, "policy", "train", "--data", "ds", "--val-data", "--out", "run"]
    log = _sh([*train, "--encoder", "trainable", "--set", "steps=1", "batch_size=1"], tmp_path, env)
    assert "unavailable" not in log, log  # the kernel's C source was read from the wheel
    assert (tmp_path / "run" / "last.safetensors").is_file()

    run = [lp, "run", "pick up the blue cup", "--seed", "1000001", "--out", "r"]
    out = _sh([*run, "--no-video", "--perception", "oracle", "--no-progress"], tmp_path, env)
    assert "pick succeeded" in out, out
    assert "Loading weights" not in out  # the word encoder's bar is silenced
    assert "... grounding the sentences" in out  # the status lines, on stderr

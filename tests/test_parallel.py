"""langpolicy.parallel: the Ray backend gives the local backend's dataset and metrics, a
Ray worker killed mid-episode has its episode redone, a killed driver resumes; Ray missing,
an unreachable address and bad options are one clear error each."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from data.conftest import digests
from langpolicy import parallel
from langpolicy.cli import main
from langpolicy.data.generate import GenerateConfig, generate
from langpolicy.data.manifest import chunk_files, load_manifest
from langpolicy.errors import UnknownNameError
from langpolicy.evaluate.evaluate import evaluate_seeds
from langpolicy.parallel import Backend, BackendError, connect, use_backend
from langpolicy.policy.checkpoint import save_policy
from policy.conftest import make_policy

SEED, EPISODES, CHUNK = 157, 3, 2
"""Real physics: seeds 157.. give 3 episodes and 2 expert failures (tests/data/conftest)."""
RAY = Backend("ray")


def _cfg(out: Path, **kw: Any) -> GenerateConfig:
    return GenerateConfig(out, EPISODES, seed=SEED, chunk_size=CHUNK, progress=False, **kw)


# --- options and errors (no Ray session needed) -----------------------------------------------
def test_bad_backend_options_are_refused_naming_the_valid_ones() -> None:
    with pytest.raises(UnknownNameError, match="unknown backend 'spark'; valid: 'local', 'ray'"):
        Backend("spark")
    with pytest.raises(BackendError, match="needs --backend ray"):
        Backend("local", "auto")
    with pytest.raises(BackendError, match="auto or HOST:PORT"):
        Backend("ray", "headnode")
    with pytest.raises(BackendError, match="auto or HOST:PORT"):
        Backend("ray", "headnode:99999")
    assert Backend("ray", "10.0.0.5:6379").address == "10.0.0.5:6379"  # the edge: accepted


def test_ray_missing_is_one_error_saying_what_to_install(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(BackendError, match=r"pip install 'langpolicy\[ray\]'"):
        connect(RAY)
    with pytest.raises(BackendError, match="needs Ray"):
        generate(_cfg(tmp_path / "ds", backend=RAY))
    assert not (tmp_path / "ds").exists()  # refused before anything is written
    with use_backend(Backend()):  # the local backend never imports Ray
        assert parallel.current_backend().is_local


def test_an_unreachable_address_is_an_error_within_the_timeout(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    ray = pytest.importorskip("ray")
    monkeypatch.setattr(ray, "is_initialized", lambda: False)
    monkeypatch.setattr(parallel, "CONNECT_TIMEOUT_S", 2.0)
    with pytest.raises(BackendError, match=r"no Ray cluster answers at 127\.0\.0\.1:1 within 2 s"):
        connect(Backend("ray", "127.0.0.1:1"))
    argv = ["generate", "--out", str(tmp_path / "ds"), "--episodes", "2", "--no-progress"]
    assert main([*argv, "--backend", "ray", "--ray-address", "127.0.0.1:1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "ray start --head" in err[0]


# --- a local Ray: equal results, a killed worker, a killed driver -------------------------------
@pytest.fixture(scope="module")
def ray_session() -> Iterator[Any]:
    ray = pytest.importorskip("ray")
    os.environ.setdefault("MUJOCO_GL", "egl")
    for attempt in range(3):  # Ray waits 30 s for its raylet: a loaded machine can miss that
        try:
            ray.init(num_cpus=2, include_dashboard=False, logging_level="ERROR")
            break
        except Exception:
            ray.shutdown()
            if attempt == 2:
                raise
    yield ray
    ray.shutdown()


@pytest.fixture(scope="module")
def local_reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("local") / "ds"
    assert generate(_cfg(root, workers=1)).complete
    return root


def _ray_workers() -> list[int]:
    """Ray worker processes now running a task (their title names the task function)."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if (d / "cmdline").read_bytes().startswith(b"ray::_ray_task"):
                    out.append(int(d.name))
            except OSError:
                continue
    return out


def test_ray_generate_is_byte_identical_and_survives_a_killed_worker(
    ray_session: Any, local_reference: Path, tmp_path: Path
) -> None:
    killed: list[int] = []

    def kill_one() -> None:  # SIGKILL a worker mid-episode (a seed takes about a second)
        deadline = time.monotonic() + 60
        while not killed and time.monotonic() < deadline:
            busy = _ray_workers()
            if busy:
                time.sleep(0.3)
                os.kill(busy[0], signal.SIGKILL)
                killed.append(busy[0])
            time.sleep(0.05)

    killer = threading.Thread(target=kill_one)
    killer.start()
    result = generate(_cfg(tmp_path / "ds", workers=2, backend=RAY))
    killer.join()
    assert killed, "no Ray worker was seen running a task"
    assert result.complete and result.episodes == EPISODES
    assert digests(tmp_path / "ds") == digests(local_reference)
    assert load_manifest(tmp_path / "ds")["shards"]["0/1"]["backend"] == "ray"


def test_a_killed_ray_driver_resumes_to_the_same_dataset(
    ray_session: Any, local_reference: Path, tmp_path: Path
) -> None:
    out = tmp_path / "ds"
    argv = [
        sys.executable, "-m", "langpolicy.cli", "generate", "--out", str(out),
        "--episodes", str(EPISODES), "--seed", str(SEED), "--chunk-size", str(CHUNK),
        "--workers", "2", "--no-progress", "--backend", "ray",
        "--ray-address", ray_session.get_runtime_context().gcs_address,
    ]  # fmt: skip
    env = {**os.environ, "MUJOCO_GL": "egl"}
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 180
    while not chunk_files(out) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.1)
    proc.kill()
    _, err = proc.communicate()
    first = digests(out)
    assert first and len(first) < len(digests(local_reference)), err.decode()[-2000:]
    assert load_manifest(out)["status"] != "complete"
    done = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    assert digests(out) == digests(local_reference)
    rerun = load_manifest(out)["shards"]["0/1"]["chunks_written"]
    assert rerun and not set(rerun) & set(first)  # what the killed driver wrote was kept


def test_ray_evaluate_writes_the_local_metrics_byte_for_byte(
    ray_session: Any, tmp_path: Path
) -> None:
    model = tmp_path / "tiny.safetensors"
    save_policy(make_policy(), model, {"max_pick_steps": 4, "max_pour_steps": 4})
    kw: dict[str, Any] = {"perception": "oracle", "progress": False, "grounding": "off"}
    kw |= {"expert_filter": False, "expert": False}  # the policy's episodes alone: fast
    metrics = {}
    for name, backend, workers in (("local", None, 1), ("ray", RAY, 2)):
        out = tmp_path / name
        evaluate_seeds(model, 1_000_000, 3, workers=workers, out=out, backend=backend, **kw)
        written = json.loads((out / "metrics.json").read_bytes())
        assert written.pop("provenance")["date"]  # the run's own machine and time
        metrics[name] = json.dumps(written, indent=2).encode()
        runs = [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines()]
        assert sorted(r["seed"] for r in runs) == [1_000_000 + i for i in range(3)]
    assert metrics["ray"] == metrics["local"]


def _no_state() -> None:
    return None


def _sleep_and_log(_: None, item: tuple[str, int]) -> tuple[float, float]:
    """Sleep 0.5 s; (start, end) wall times, for counting overlapping tasks."""
    t0 = time.time()
    time.sleep(0.5)
    return t0, time.time()


def _most_at_once(spans: list[tuple[float, float]]) -> int:
    return max(sum(s <= t < e for s, e in spans) for t, _ in spans)


@pytest.mark.parametrize("workers", [1, 2])
def test_ray_runs_at_most_workers_tasks_at_once(ray_session: Any, workers: int) -> None:
    # the session has 2 CPUs, so a pool that queued more tasks than `workers` would run 2
    ray_session.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # no tests/ there
    job = parallel.Job(_no_state, (), _sleep_and_log, "test worker")
    with parallel.open_pool(RAY, workers, job) as pool:
        spans = [span for _, span in pool.map_unordered((i, ("x", i)) for i in range(6))]
    assert len(spans) == 6
    assert _most_at_once(spans) == workers

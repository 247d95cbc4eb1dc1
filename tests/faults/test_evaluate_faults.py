"""`langpolicy evaluate` under faults: bad model files, a dead worker, Ctrl-C, a full disk,
a torn journal, other arguments in --out, an --out that is a file, bad tasks files."""

from __future__ import annotations

import json
import os
import signal
import uuid
from pathlib import Path

import numpy as np
import pytest

from faults.conftest import assert_clean, cli, ctrl_c, start, tagged, wait_for
from langpolicy.cli import main
from langpolicy.errors import InvalidInputError
from langpolicy.evaluate.evaluate import evaluate_seeds
from langpolicy.evaluate.tasks import TaskSpec, resolve
from langpolicy.grounding.parser import SHIPPED_GROUNDER

episodes = pytest.mark.skipif(
    not SHIPPED_GROUNDER.is_file(),
    reason=f"evaluation grounds each sentence and needs the shipped grounder {SHIPPED_GROUNDER}",
)


def _args(model: Path, out: Path, episodes: int = 2, workers: int = 2, *extra: str) -> list[str]:
    # no grounding: the faults are in evaluate's plumbing, and each process would load MiniLM
    return [
        "evaluate", "--model", str(model), "--perception", "oracle", "--out", str(out),
        "--episodes", str(episodes), "--workers", str(workers), "--grounding", "off", *extra,
    ]  # fmt: skip


def _journal(out: Path) -> list[dict]:
    path = out / "episodes.jsonl"
    return [json.loads(x) for x in path.read_text().splitlines()] if path.is_file() else []


@pytest.mark.parametrize("damage", ["random", "truncated"])
def test_a_bad_model_stops_at_once_with_workers(
    damage: str, tiny_model: Path, tmp_path: Path
) -> None:
    bad = tmp_path / "bad.safetensors"
    data = tiny_model.read_bytes()
    rng = np.random.default_rng(0)
    bad.write_bytes(rng.bytes(len(data)) if damage == "random" else data[: len(data) // 3])
    res = cli(*_args(bad, tmp_path / "out"), cwd=tmp_path, timeout=60)  # a hang fails here
    assert "bad.safetensors" in assert_clean(res.stderr, res.returncode)
    assert not (tmp_path / "out").exists()  # refused before any directory or worker


@episodes
def test_a_worker_killed_stops_the_run_and_keeps_the_finished_episodes(
    tiny_model: Path, tmp_path: Path
) -> None:
    out, tag = tmp_path / "out", f"worker-kill-{uuid.uuid4().hex}"
    proc = start(*_args(tiny_model, out, 8), cwd=tmp_path, tag=tag)
    wait_for(lambda: len(_journal(out)) >= 1, what="a first episode")
    workers = [p for p in tagged(tag) if p != proc.pid and b"spawn_main" in _cmd(p)]
    os.kill(workers[0], signal.SIGKILL)
    _, err = proc.communicate(timeout=30)
    line = assert_clean(err, proc.returncode)
    assert f"pid {workers[0]}" in line and "SIGKILL" in line
    assert len(_journal(out)) >= 1 and not tagged(tag)


def _cmd(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


@episodes
def test_ctrl_c_keeps_what_finished_and_the_rerun_resumes_to_the_same_metrics(
    tiny_model: Path, tmp_path: Path
) -> None:
    out, tag = tmp_path / "out", f"ctrl-c-{uuid.uuid4().hex}"
    proc = start(*_args(tiny_model, out, 3, 1), cwd=tmp_path, tag=tag)
    wait_for(lambda: len(_journal(out)) >= 1, what="a first episode")
    rc, err = ctrl_c(proc)
    line = assert_clean(err, rc, want=130)
    kept = _journal(out)
    assert "interrupted" in line and f"{len(kept)} finished episode(s) kept" in line
    assert not tagged(tag)
    res = cli(*_args(tiny_model, out, 3, 1), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    resumed = _journal(out)
    assert [e["seed"] for e in resumed] == [1_000_000 + i for i in range(3)]
    assert all(e in resumed for e in kept)  # what finished was not run again
    straight = evaluate_seeds(
        tiny_model, 1_000_000, 3, perception="oracle", progress=False, grounding="off"
    )
    got = json.loads((out / "metrics.json").read_text())
    assert got.pop("provenance")["date"] and straight["metrics"].pop("provenance")["date"]
    assert json.dumps(got, sort_keys=True) == json.dumps(
        json.loads(json.dumps(straight["metrics"])), sort_keys=True
    )


@episodes
def test_a_full_disk_is_one_error_and_the_lines_written_stay_whole(
    tiny_model: Path, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    res = cli(*_args(tiny_model, out, 2, 1), cwd=tmp_path, fsize=3_500)  # run.json, one line
    line = assert_clean(res.stderr, res.returncode)
    assert "File too large" in line and "run the same command again to resume" in line
    kept = _journal(out)  # every line parses
    res = cli(*_args(tiny_model, out, 2, 1), cwd=tmp_path)  # the disk has room again
    assert res.returncode == 0, res.stderr
    assert all(e in _journal(out) for e in kept) and len(_journal(out)) == 2


@episodes
def test_a_torn_last_line_is_cut_and_its_episode_run_again(
    tiny_model: Path, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    assert main(_args(tiny_model, out, 2, 1)) == 0
    lines = (out / "episodes.jsonl").read_text().splitlines(keepends=True)
    before = json.loads((out / "metrics.json").read_text())
    torn = lines[1][: len(lines[1]) // 2] + os.urandom(7).hex()  # a write cut by a kill -9
    (out / "episodes.jsonl").write_text(lines[0] + torn)
    assert main(_args(tiny_model, out, 2, 1)) == 0
    assert (out / "episodes.jsonl").read_text().splitlines(keepends=True) == lines
    after = json.loads((out / "metrics.json").read_text())
    assert after.pop("provenance") and before.pop("provenance")  # the runs' own dates
    assert after == before
    (out / "episodes.jsonl").write_bytes(os.urandom(64) + b"\n" + lines[1].encode())
    assert main(_args(tiny_model, out, 2, 1)) == 2  # damage before the end: named, not guessed


@episodes
def test_other_arguments_are_refused_naming_the_argument(
    tiny_model: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    assert main(_args(tiny_model, out, 1, 1)) == 0
    before = (out / "episodes.jsonl").read_bytes()
    capsys.readouterr()
    assert main([*_args(tiny_model, out, 1, 1), "--seed", "1000005"]) == 2
    assert "--seed: 1000000 there, 1000005 asked" in capsys.readouterr().err
    assert main([*_args(tiny_model, out, 1, 1), "--push"]) == 2
    assert "--push: False there, True asked" in capsys.readouterr().err
    assert (out / "episodes.jsonl").read_bytes() == before
    legacy = tmp_path / "legacy"
    legacy.mkdir()
    (legacy / "metrics.json").write_text("{}")  # results of unknown arguments
    assert main(_args(tiny_model, legacy, 1, 1)) == 2
    assert "refusing to overwrite" in capsys.readouterr().err


def test_an_out_that_is_a_file_is_refused_before_any_work(
    tiny_model: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    target = tmp_path / "results.txt"
    target.write_text("mine")
    assert main(_args(tiny_model, target, 50, 1)) == 2
    assert target.read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.txt"]  # no run was begun
    assert "exists and is not a directory" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b'{"seed": 1000000}\n{"seed": 1000001, "pick_text": "caf\xe9"}\n', ":2: not UTF-8"),
        (b'{"seed": 1000000}\n{"seed": 99999999999999999999}\n', ":2: field 'seed'"),
        ('{"seed": 1000000, "pick_text": "拿起绿色的杯子"}\n'.encode(), ":1: the pick_text"),
        (b'{"seed": 1000000, "pour_text": "?!..."}\n', ":1: the pour_text"),
        (b'{"seed": 1000000}\n[1, 2\n', ":2: not valid JSON"),
    ],
)
def test_bad_tasks_files_name_the_file_and_line(
    content: bytes,
    message: str,
    tiny_model: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    tasks = tmp_path / "tasks.jsonl"
    tasks.write_bytes(content)
    assert main([*_args(tiny_model, tmp_path / "out", 1, 1), "--tasks", str(tasks)]) == 2
    err = capsys.readouterr().err
    assert f"{tasks}{message}" in err and "Traceback" not in err


def test_the_library_refuses_a_sentence_with_no_word_it_reads() -> None:
    for text in ("", "   ", "?!...", "拿起绿色的杯子"):
        with pytest.raises(InvalidInputError):
            resolve(TaskSpec(1_000_000, pick_text=text or " "))
    with pytest.raises(InvalidInputError, match="pour_text"):
        resolve(TaskSpec(1_000_000, pour_text="!!!"))

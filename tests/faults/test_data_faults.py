"""Datasets under faults: one bit flipped in raw or in compressed chunk data, a chunk of
random bytes (reader, `dataset stats`, `policy train`); `generate` under a file-size limit,
Ctrl-C, kill -9, and a second run on a locked folder."""

from __future__ import annotations

import json
import os
import signal
import threading
import uuid
from pathlib import Path

import h5py
import numpy as np
import pytest

from data.conftest import fake_builder
from faults.conftest import assert_clean, cli, ctrl_c, start, tagged, wait_for
from langpolicy.cli import main
from langpolicy.data import generate as gen
from langpolicy.data.dataset import DemonstrationDataset
from langpolicy.data.generate import GenerateConfig, generate
from langpolicy.data.manifest import chunk_files, load_manifest, running_alone
from langpolicy.data.schema import CorruptChunkError

CHUNK = "chunk-000000.h5"


@pytest.fixture
def dataset(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """4 fake episodes (real scenes and sentences, fake motion) in one chunk."""
    monkeypatch.setattr(gen, "make_env", lambda: None)
    monkeypatch.setattr(gen, "build_episode", fake_builder())
    root = tmp_path / "ds"
    assert generate(GenerateConfig(root, 4, seed=0, chunk_size=4, progress=False)).complete
    return root


def _flip(path: Path, offset: int, bit: int = 3) -> None:
    data = bytearray(path.read_bytes())
    data[offset] ^= 1 << bit
    path.write_bytes(bytes(data))


def _raw_offset(path: Path) -> int:
    """The file offset of an uncompressed dataset's first byte (no structure depends on it)."""
    with h5py.File(path, "r") as f:
        offset = f["episode/poured_fraction"].id.get_offset()
    assert offset is not None
    return int(offset)


def _compressed_offset(path: Path) -> int:
    """An offset in the middle of the first gzip-compressed chunk of any dataset."""
    found: list[int] = []

    def visit(name: str, obj: object) -> None:
        if not found and isinstance(obj, h5py.Dataset) and obj.compression == "gzip":
            info = obj.id.get_chunk_info(0)
            found.append(int(info.byte_offset + info.size // 2))

    with h5py.File(path, "r") as f:
        f.visititems(visit)
    assert found, "no compressed dataset"
    return found[0]


def _train(root: Path, tmp_path: Path) -> list[str]:
    return [
        "policy", "train", "--data", str(root), "--val-data", "--out", str(tmp_path / "run"),
        "--encoder", "trainable", "--set", "steps=2", "batch_size=2",
    ]  # fmt: skip


def test_one_bit_flipped_in_raw_data_is_refused_by_name(
    dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = dataset / "chunks" / CHUNK
    _flip(path, _raw_offset(path))
    with pytest.raises(CorruptChunkError, match=rf"{CHUNK}: checksum mismatch"):
        DemonstrationDataset(dataset)
    assert main(_train(dataset, tmp_path)) == 2
    assert f"{CHUNK}: checksum mismatch" in capsys.readouterr().err
    assert not (tmp_path / "run" / "last.safetensors").exists()
    assert main(["dataset", "stats", str(dataset), "--no-contact-sheet"]) == 2
    err = capsys.readouterr().err
    assert f"{CHUNK}: checksum mismatch" in err and "Traceback" not in err


@pytest.mark.parametrize("verify", ["--verify", "--no-verify"])
def test_a_flip_in_compressed_data_is_an_error_not_a_traceback(
    verify: str, dataset: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = dataset / "chunks" / CHUNK
    _flip(path, _compressed_offset(path))
    assert main(["dataset", "stats", str(dataset), verify, "--no-contact-sheet"]) == 2
    err = capsys.readouterr().err
    assert CHUNK in err and ("damaged" in err or "checksum mismatch" in err)
    assert "Traceback" not in err


def test_a_chunk_of_random_bytes_is_refused_by_name(
    dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = dataset / "chunks" / CHUNK
    path.write_bytes(np.random.default_rng(0).bytes(path.stat().st_size))
    with pytest.raises(CorruptChunkError, match=CHUNK):
        DemonstrationDataset(dataset)
    assert main(["dataset", "stats", str(dataset)]) == 2
    assert CHUNK in capsys.readouterr().err
    (dataset / "manifest.json").write_bytes(os.urandom(100))
    assert main(["dataset", "stats", str(dataset)]) == 2
    assert "manifest.json" in capsys.readouterr().err


def _generate(out: Path, episodes: int, workers: int = 2) -> list[str]:
    return [
        "generate", "--out", str(out), "--episodes", str(episodes), "--chunk-size", "1",
        "--workers", str(workers), "--seed", "157", "--no-progress",
    ]  # fmt: skip


def test_a_full_disk_stops_generate_cleanly_and_the_rerun_completes(tmp_path: Path) -> None:
    out, tag = tmp_path / "ds", f"gen-efbig-{uuid.uuid4().hex}"
    res = cli(*_generate(out, 2), cwd=tmp_path, fsize=20_000, tag=tag)
    line = assert_clean(res.stderr, res.returncode)  # not 139 (segfault)
    assert "File too large" in line and "chunks/chunk-00000" in line
    assert not tagged(tag)  # no orphaned worker or resource tracker
    shard = load_manifest(out)["shards"]["0/1"]
    assert shard["status"] == "interrupted" and "File too large" in shard["error"]
    assert [p.name for p in (out / "chunks").iterdir() if p.name.startswith(".")] == []
    res = cli(*_generate(out, 2), cwd=tmp_path)
    assert res.returncode == 0 and "complete; 2 episodes" in res.stdout, res.stderr


def test_ctrl_c_stops_generate_with_one_line(tmp_path: Path) -> None:
    out, tag = tmp_path / "ds", f"gen-sigint-{uuid.uuid4().hex}"
    proc = start(*_generate(out, 12), cwd=tmp_path, tag=tag)
    wait_for(lambda: bool(chunk_files(out)), what="a first chunk")
    rc, err = ctrl_c(proc)
    line = assert_clean(err, rc, want=130)
    assert "interrupted" in line and "run the same command again to resume" in line
    assert load_manifest(out)["shards"]["0/1"]["status"] == "interrupted"
    assert not tagged(tag)


def test_workers_of_a_killed_generate_exit_by_themselves(tmp_path: Path) -> None:
    out, tag = tmp_path / "ds", f"gen-kill9-{uuid.uuid4().hex}"
    proc = start(*_generate(out, 12), cwd=tmp_path, tag=tag)
    wait_for(lambda: bool(chunk_files(out)), what="a first chunk")
    assert len(tagged(tag)) >= 3  # the parent, its workers, the resource tracker
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    # a worker finishes the episode in hand (seconds), then sees its parent gone
    wait_for(lambda: not tagged(tag), timeout=60, what="the workers to exit")


def test_a_second_generate_on_a_locked_folder_names_the_other_process(
    dataset: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["generate", "--out", str(dataset), "--episodes", "4", "--chunk-size", "4"]
    with running_alone(dataset, "shard-0-of-1"):  # as a running generate holds it
        # refused, not queued: a generate that waited for the lock would still be running
        # when the lock's holder (this test) asks; the join bounds a hang, it times nothing
        result: list[int] = []
        worker = threading.Thread(
            target=lambda: result.append(main([*argv, "--no-progress", "--workers", "1"])),
            daemon=True,
        )
        worker.start()
        worker.join(timeout=120)
        assert not worker.is_alive() and result == [2]
    err = capsys.readouterr().err
    assert "another process is already generating" in err and f"pid {os.getpid()}" in err
    assert json.loads((dataset / "manifest.json").read_text())["status"] == "complete"

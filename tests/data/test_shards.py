"""Chunk files: round trip, atomic replace, ENOSPC leaves nothing partial, corruption named."""

from __future__ import annotations

import errno
import os
import re
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest

from langpolicy.data import shards
from langpolicy.data.columns import read_records
from langpolicy.data.schema import (
    CorruptChunkError,
    DatasetWriteError,
    FailureRecord,
)
from langpolicy.data.shards import read_chunk_info, write_chunk

from .conftest import fake_episode


def _write(path: Path, start: int = 10, n: int = 3, failed: tuple[int, ...] = (11,)) -> Any:
    eps = [fake_episode(s) for s in range(start, start + n) if s not in failed]
    fails = [FailureRecord(s, "pour", "missed", True, False) for s in failed]
    return write_chunk(path, 0, start, start + n, eps, fails, False)


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if ".tmp-" in p.name)


def test_round_trip_keeps_every_field_and_accounts_for_every_seed(tmp_path: Path) -> None:
    path = tmp_path / "chunk-000000.h5"
    info = _write(path)
    assert (info.seed_start, info.seed_end, info.seeds, info.failure_seeds) == (
        10,
        13,
        (10, 12),
        (11,),
    )
    eps, fails = read_records(path)
    assert [e.seed for e in eps] == [10, 12] and [f.seed for f in fails] == [11]
    want = fake_episode(12)
    got = eps[1]
    assert got.pour.sentence == want.pour.sentence and got.pour.quantity == want.pour.quantity
    assert got.pick.image_png == want.pick.image_png
    assert got.pour.states.dtype == np.float32
    np.testing.assert_array_equal(got.pour.states, want.pour.states)
    np.testing.assert_array_equal(got.pick.commands, want.pick.commands)
    assert got.pick.candidates == want.pick.candidates
    assert got.objects == want.objects and got.particles == want.particles
    # rewriting what was read gives the same checksum: the chunk content is canonical
    again = write_chunk(tmp_path / "again.h5", 0, 10, 13, eps, fails, False)
    assert again.digest == info.digest
    assert read_chunk_info(path, verify=True).digest == info.digest
    assert _leftovers(tmp_path) == []


def test_seeds_must_be_covered_exactly(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"cover seeds \[0, 3\)"):
        write_chunk(tmp_path / "c.h5", 0, 0, 3, [fake_episode(0)], [], False)
    assert list(tmp_path.iterdir()) == []


def test_a_failing_write_keeps_the_old_file_and_leaves_no_temp(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "chunk-000000.h5"
    old = _write(path)
    before = path.read_bytes()
    calls = {"n": 0}
    real_put = shards._put

    def put_then_crash(*args: Any) -> None:
        calls["n"] += 1
        if calls["n"] == 5:
            raise KeyboardInterrupt  # killed in the middle of writing datasets
        real_put(*args)

    monkeypatch.setattr(shards, "_put", put_then_crash)
    with pytest.raises(KeyboardInterrupt):
        _write(path, failed=())
    assert path.read_bytes() == before
    assert read_chunk_info(path, verify=True).digest == old.digest
    assert _leftovers(tmp_path) == []


@pytest.mark.parametrize("where", ["dataset", "fsync"])
def test_disk_full_raises_a_write_error_and_leaves_nothing_partial(
    where: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def full(*args: Any, **kwargs: Any) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    if where == "dataset":
        monkeypatch.setattr(shards, "_put", full)
    else:
        monkeypatch.setattr(os, "fsync", full)
    path = tmp_path / "chunk-000000.h5"
    with pytest.raises(DatasetWriteError) as info:
        _write(path)
    assert info.value.errno == errno.ENOSPC
    assert str(path) in str(info.value) and "ENOSPC" in str(info.value)
    assert list(tmp_path.iterdir()) == []


def test_a_truncated_chunk_is_named_in_the_error(tmp_path: Path) -> None:
    path = tmp_path / "chunk-000000.h5"
    _write(path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(CorruptChunkError, match=re.escape(str(path))):
        read_chunk_info(path)
    path.write_bytes(b"")
    with pytest.raises(CorruptChunkError, match="cannot be opened"):
        read_chunk_info(path)


def test_changed_contents_fail_the_checksum(tmp_path: Path) -> None:
    path = tmp_path / "chunk-000000.h5"
    _write(path)
    with h5py.File(path, "r+") as f:
        f["pick/states"][0, 0] += 1.0
    read_chunk_info(path)  # structure is fine ...
    with pytest.raises(CorruptChunkError, match="checksum mismatch"):
        read_chunk_info(path, verify=True)  # ... the contents are not


def test_a_chunk_without_completion_marker_is_rejected(tmp_path: Path) -> None:
    path = tmp_path / "chunk-000000.h5"
    _write(path)
    with h5py.File(path, "r+") as f:
        f.attrs["complete"] = False
    with pytest.raises(CorruptChunkError, match="completion marker"):
        read_chunk_info(path)


@pytest.mark.parametrize("version", [0, 2])
def test_a_chunk_of_another_dataset_version_is_refused(tmp_path: Path, version: int) -> None:
    from langpolicy.data.schema import ATTR_VERSION, DATASET_VERSION

    assert DATASET_VERSION == 1
    path = tmp_path / "chunk-000000.h5"
    _write(path)
    with h5py.File(path, "r+") as f:
        f.attrs[ATTR_VERSION] = version
    with pytest.raises(CorruptChunkError, match=f"dataset version {version}, expected 1"):
        read_chunk_info(path)
    with h5py.File(path, "r+") as f:
        f.attrs[ATTR_VERSION] = 1
    assert read_chunk_info(path, verify=True).seed_start == 10  # back to 1: whole again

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


def test_the_header_says_what_read_chunk_info_returns(tmp_path: Path) -> None:
    path = tmp_path / "chunk-000007.h5"
    eps = [fake_episode(s, heldout=True) for s in (20, 21)]
    info = write_chunk(path, 7, 20, 22, eps, [], True)
    again = read_chunk_info(path, verify=True)
    assert again == info
    assert (again.path, again.index, again.heldout_words) == (path, 7, True)
    assert again.bytes == path.stat().st_size and len(again.digest) == 64
    assert _write(tmp_path / "plain.h5").heldout_words is False


def _edit_attrs(path: Path, **change: Any) -> None:
    with h5py.File(path, "r+") as f:
        for key, value in change.items():
            if value is None:
                del f.attrs[key]
            else:
                f.attrs[key] = value


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"format": "something-else"}, "is not a langpolicy-dataset-chunk file"),
        ({"format": None}, "is not a langpolicy-dataset-chunk file"),
        ({"dataset_version": None}, "dataset version None, expected 1"),
        ({"complete": None}, "has no completion marker"),
        ({"n_episodes": 3}, "episode or failure count differs from its header"),
        ({"n_failures": 0}, "episode or failure count differs from its header"),
        ({"seed_end": 14}, r"seeds do not cover \[10, 14\) exactly once"),
        ({"seed_start": 9}, r"seeds do not cover \[9, 13\) exactly once"),
        ({"seed_start": None}, "is damaged: KeyError"),
    ],
)
def test_each_header_check_names_the_chunk_and_what_is_wrong(
    tmp_path: Path, change: dict[str, Any], message: str
) -> None:
    path = tmp_path / "chunk-000000.h5"
    _write(path)
    _edit_attrs(path, **change)
    with pytest.raises(CorruptChunkError, match=f"^chunk {re.escape(str(path))}.*{message}"):
        read_chunk_info(path)


@pytest.mark.parametrize("last_only", [False, True])
def test_offsets_that_do_not_match_the_arrays_are_named(tmp_path: Path, last_only: bool) -> None:
    path = tmp_path / "chunk-000000.h5"
    _write(path)
    with h5py.File(path, "r+") as f:
        offsets = f["pour/offsets"][()]
        del f["pour/offsets"]
        if last_only:
            offsets[-1] -= 1  # the right length, but it stops short of the arrays' end
        else:
            offsets = offsets[:-1]
        f["pour/offsets"] = offsets
    with pytest.raises(CorruptChunkError, match="pour offsets do not match its arrays"):
        read_chunk_info(path)


def test_a_chunk_without_its_checksum_reads_but_does_not_verify(tmp_path: Path) -> None:
    path = tmp_path / "chunk-000000.h5"
    _write(path)
    _edit_attrs(path, content_sha256=None)
    assert read_chunk_info(path).digest == ""
    with pytest.raises(CorruptChunkError, match="checksum mismatch"):
        read_chunk_info(path, verify=True)


@pytest.mark.parametrize("dataset", ["pour/sentence", "pick/image_png", "pour/phase"])
def test_the_checksum_covers_strings_bytes_and_numbers(tmp_path: Path, dataset: str) -> None:
    path = tmp_path / "chunk-000000.h5"
    _write(path)
    with h5py.File(path, "r+") as f:
        ds = f[dataset]
        if dataset.endswith("sentence"):
            ds[0] = ds.asstr()[0] + " please"
        elif dataset.endswith("png"):
            ds[0] = np.concatenate([ds[0], np.zeros(1, dtype=np.uint8)])
        else:
            ds[0] = ds[0] + 0.5
    read_chunk_info(path)  # the structure is whole
    with pytest.raises(CorruptChunkError, match="checksum mismatch"):
        read_chunk_info(path, verify=True)


def test_the_checksum_is_the_documented_sha256(tmp_path: Path) -> None:
    """The digest is every existing dataset's contract: written out here from its definition
    (attributes but the digest and the marker, sorted, as key=repr; then each dataset, sorted
    by name: name:shape:dtype; then strings and byte strings each with an 8-byte little-endian
    length, numbers as their bytes)."""
    import hashlib

    path = tmp_path / "tiny.h5"
    with h5py.File(path, "w") as f:
        f.attrs["b"] = "two"
        f.attrs["a"] = "one"
        f.attrs["content_sha256"] = "ignored"
        f.attrs["complete"] = "ignored"
        f.create_dataset("g/text", data=np.array([["hi", "héllo"]], dtype=object),
                         dtype=h5py.string_dtype())  # fmt: skip
        blob = f.create_dataset("g/blob", (1, 2), dtype=h5py.vlen_dtype(np.uint8))
        blob[0, 0], blob[0, 1] = np.array([1, 2, 3], dtype=np.uint8), np.array([], np.uint8)
        f.create_dataset("n", data=np.array([[1, 2], [3, 4]], dtype="<i2"))
    h = hashlib.sha256()
    h.update(b"a='one';b='two';")
    h.update(b"g/blob:(1, 2):|O;" + (3).to_bytes(8, "little") + b"\x01\x02\x03")
    h.update((0).to_bytes(8, "little"))
    h.update(b"g/text:(1, 2):|O;" + (2).to_bytes(8, "little") + b"hi")
    h.update(len("héllo".encode()).to_bytes(8, "little") + "héllo".encode())
    h.update(b"n:(2, 2):<i2;" + b"\x01\x00\x02\x00\x03\x00\x04\x00")
    with h5py.File(path, "r") as f:
        assert shards.content_digest(f) == h.hexdigest()


@pytest.mark.parametrize(
    ("err", "says", "full"),
    [
        (OSError(errno.EFBIG, "File too large"), "(EFBIG: File too large)", True),
        (OSError(errno.EACCES, "Permission denied"), "(EACCES: Permission denied)", False),
        (OSError("no errno at all"), "(OSError: no errno at all)", False),
        (OSError(9999, "an errno without a name"), "(OSError: an errno without a name)", False),
    ],
)
def test_write_errors_say_why_and_whether_the_disk_is_full(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, err: OSError, says: str, full: bool
) -> None:
    def fail(*args: Any) -> None:
        raise err

    monkeypatch.setattr(shards, "_put", fail)
    path = tmp_path / "chunk-000000.h5"
    with pytest.raises(DatasetWriteError) as info:
        _write(path)
    text = str(info.value)
    assert f"writing {path} failed {says}" in text
    assert text.endswith("; the disk is full or a file-size limit was hit") is full
    assert info.value.errno == (err.errno or 0)
    assert list(tmp_path.iterdir()) == []


def test_hdf5_writes_nothing_to_the_disk_itself(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The chunk is built in memory (no backing file, which a full disk would break half way):
    nothing appears in the working directory, only the chunk where it was asked for."""
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    _write(tmp_path / "chunk-000000.h5")
    assert list(cwd.iterdir()) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["chunk-000000.h5", "cwd"]


def test_a_chunk_without_the_heldout_attribute_is_a_training_chunk(tmp_path: Path) -> None:
    path = tmp_path / "chunk-000000.h5"
    _write(path)
    _edit_attrs(path, heldout_words=None)
    assert read_chunk_info(path).heldout_words is False

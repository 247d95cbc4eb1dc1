"""Chunks and manifests survive a round trip, whatever their seeds (hypothesis)."""

from __future__ import annotations

import dataclasses
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from langpolicy.data.columns import read_records
from langpolicy.data.manifest import (
    DatasetArgs,
    args_of,
    load_manifest,
    prepare_dir,
)
from langpolicy.data.schema import DatasetError, FailureRecord
from langpolicy.data.shards import read_chunk_info, write_chunk

from .conftest import fake_episode

PROPERTY = settings(max_examples=25, deadline=None, derandomize=True, database=None)


def _same(a: Any, b: Any) -> bool:
    """Deep equality for records: dataclasses, mappings, sequences and arrays (dtype too)."""
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        return type(a) is type(b) and all(
            _same(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a)
        )
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.dtype == b.dtype and a.shape == b.shape and bool(np.array_equal(a, b))
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return bool(a == b)


@st.composite
def chunks(draw: st.DrawFn) -> tuple[int, int, list[int], bool]:
    start = draw(st.integers(0, 5000))
    n = draw(st.integers(1, 5))
    failed = draw(st.lists(st.integers(start, start + n - 1), unique=True, max_size=n))
    return start, n, sorted(failed), draw(st.booleans())


@settings(PROPERTY, max_examples=10)
@given(chunks())
def test_a_chunk_reads_back_every_record_it_was_written_with(
    chunk: tuple[int, int, list[int], bool],
) -> None:
    start, n, failed, heldout = chunk
    eps = [fake_episode(s, heldout) for s in range(start, start + n) if s not in failed]
    fails = [FailureRecord(s, "pour", f"missed {s}", s % 2 == 0, False) for s in failed]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "chunk-000003.h5"
        info = write_chunk(path, 3, start, start + n, eps, fails, heldout)
        got_eps, got_fails = read_records(path)
        assert _same(got_eps, eps) and _same(got_fails, fails)
        if eps:  # the comparison itself tells a changed record apart
            assert not _same(got_eps, [dataclasses.replace(eps[0], seed=-1), *eps[1:]])
        again = read_chunk_info(path, verify=True)
        assert (again.seed_start, again.seed_end) == (start, start + n)
        assert again.seeds == tuple(e.seed for e in eps)
        assert again.failure_seeds == tuple(failed)
        assert again.digest == info.digest
        # what was read, written again, is the same file content (canonical chunks)
        copy = write_chunk(Path(tmp) / "copy.h5", 3, start, start + n, got_eps, got_fails, heldout)
        assert copy.digest == info.digest


@PROPERTY
@given(st.integers(0, 899_000), st.integers(1, 10_000), st.integers(1, 500), st.booleans())
def test_a_manifest_keeps_its_arguments_and_refuses_others(
    seed: int, episodes: int, chunk_size: int, heldout: bool
) -> None:
    args = DatasetArgs(seed, episodes, chunk_size, heldout)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "ds"
        prepare_dir(root, args)
        data = load_manifest(root)
        assert args_of(data) == args and data["status"] == "in-progress"
        assert data["args"] == {
            "seed": seed,
            "episodes": episodes,
            "chunk_size": chunk_size,
            "heldout_words": heldout,
        }
        prepare_dir(root, args)  # the same arguments again: accepted, unchanged
        assert args_of(load_manifest(root)) == args
        other = DatasetArgs(seed, episodes, chunk_size + 1, heldout)
        with pytest.raises(DatasetError, match="chunk_size"):
            prepare_dir(root, other)
        assert args_of(load_manifest(root)) == args


@PROPERTY
@given(st.integers(0, 899_000), st.integers(1, 500), st.integers(0, 50))
def test_chunk_ranges_tile_the_seeds(seed: int, chunk_size: int, index: int) -> None:
    args = DatasetArgs(seed, 1, chunk_size)
    lo, hi = args.chunk_range(index)
    assert (lo, hi) == (seed + index * chunk_size, seed + (index + 1) * chunk_size)
    assert args.chunk_of(lo) == args.chunk_of(hi - 1) == index
    assert args.chunk_of(hi) == index + 1

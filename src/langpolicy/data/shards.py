"""Chunk files: atomic write (temp file, fsync, os.replace), read, verify by checksum."""

from __future__ import annotations

import errno
import hashlib
import os
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from langpolicy.data import schema as S
from langpolicy.data.columns import Kind, chunk_columns, open_chunk
from langpolicy.data.schema import (
    CorruptChunkError,
    DatasetWriteError,
    EpisodeRecord,
    FailureRecord,
)


@dataclass(frozen=True)
class ChunkInfo:
    """What a verified chunk file holds: its seed range and which seeds were kept."""

    path: Path
    index: int
    seed_start: int
    seed_end: int  # exclusive: every seed in [seed_start, seed_end) was attempted
    seeds: tuple[int, ...]  # kept episodes, ascending
    failure_seeds: tuple[int, ...]
    digest: str
    bytes: int
    heldout_words: bool = False
    frames: bool = False  # the sub-tasks hold a camera frame at every step

    @property
    def n_episodes(self) -> int:
        return len(self.seeds)

    @property
    def n_failures(self) -> int:
        return len(self.failure_seeds)


_FULL = (errno.ENOSPC, errno.EFBIG, errno.EDQUOT)


# --- atomic files -------------------------------------------------------------------------
def fsync_dir(path: Path) -> None:
    """Flush a directory entry (after os.replace) where the platform allows it."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - e.g. Windows
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover - some filesystems refuse fsync on directories
        pass
    finally:
        os.close(fd)


def tmp_path_for(path: Path) -> Path:
    """A unique temp name next to `path` (same filesystem, so os.replace is atomic)."""
    return path.with_name(f".{path.name}{S.TMP_MARKER}{os.getpid()}-{uuid.uuid4().hex[:8]}")


def atomic_write(path: Path, write: Callable[[Path], object]) -> None:
    """Run `write(tmp)`, fsync tmp, then os.replace it onto `path`; on any error remove tmp.

    An OSError (disk full, ...) comes back as DatasetWriteError naming `path`; `path` itself
    is never left half-written: it is either the old file, absent, or the complete new one.
    """
    tmp = tmp_path_for(path)
    try:
        write(tmp)
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException as err:
        tmp.unlink(missing_ok=True)
        if isinstance(err, OSError) and not isinstance(err, DatasetWriteError):
            reason = errno.errorcode.get(err.errno or 0, "") if err.errno else ""
            raise DatasetWriteError(
                err.errno or 0,
                f"writing {path} failed ({reason or type(err).__name__}: "
                f"{err.strerror or err})"
                + ("; the disk is full or a file-size limit was hit" * (err.errno in _FULL)),
            ) from err
        raise
    fsync_dir(path.parent)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write `data` to `path` atomically."""
    atomic_write(path, lambda tmp: tmp.write_bytes(data))


# --- writing ------------------------------------------------------------------------------
def _put(f: h5py.File, key: str, arr: np.ndarray, kind: Kind) -> None:
    if kind == "str":
        f.create_dataset(key, data=arr, shape=arr.shape, dtype=h5py.string_dtype())
    elif kind == "bytes":
        f.create_dataset(key, data=arr, shape=arr.shape, dtype=h5py.vlen_dtype(np.uint8))
    elif arr.size >= 64:
        f.create_dataset(key, data=arr, compression="gzip", compression_opts=4, shuffle=True)
    else:
        f.create_dataset(key, data=arr, shape=arr.shape, dtype=arr.dtype)


def _build(attrs: dict[str, Any], cols: dict[str, tuple[np.ndarray, Kind]]) -> bytes:
    """The chunk file's bytes, built in memory (HDF5's core driver, no backing file): HDF5
    never writes to the disk itself, so a full disk (ENOSPC, EFBIG) fails one plain write,
    not the HDF5 library half way (which left h5py errors and, at exit, a segfault); and no
    Python callback runs inside HDF5, where a Ctrl-C would turn into an HDF5 error."""
    name = f"chunk-{uuid.uuid4().hex}.h5"
    with h5py.File(name, "w", libver="latest", driver="core", backing_store=False) as f:
        for key, value in attrs.items():
            f.attrs[key] = value
        for key, (arr, kind) in cols.items():
            _put(f, key, arr, kind)
        f.flush()
        f.attrs[S.ATTR_DIGEST] = content_digest(f)  # taken from what was written
        f.attrs[S.ATTR_COMPLETE] = True
        f.flush()
        return bytes(f.id.get_file_image())


def _fill(path: Path, attrs: dict[str, Any], cols: dict[str, tuple[np.ndarray, Kind]]) -> None:
    data = _build(attrs, cols)
    with open(path, "wb") as fh:
        fh.write(data)


def write_chunk(
    path: Path,
    index: int,
    seed_start: int,
    seed_end: int,
    episodes: Sequence[EpisodeRecord],
    failures: Sequence[FailureRecord],
    heldout_words: bool,
) -> ChunkInfo:
    """Write a chunk atomically; every seed of [seed_start, seed_end) must be accounted for."""
    seeds = sorted([e.seed for e in episodes] + [f.seed for f in failures])
    if seeds != list(range(seed_start, seed_end)):
        raise ValueError(
            f"chunk {index}: episodes + failures must cover seeds [{seed_start}, {seed_end}) "
            f"exactly once, got {len(seeds)} seeds"
        )
    attrs = {
        S.ATTR_FORMAT: S.CHUNK_FORMAT,
        S.ATTR_VERSION: S.DATASET_VERSION,
        S.ATTR_CHUNK_INDEX: index,
        S.ATTR_SEED_START: seed_start,
        S.ATTR_SEED_END: seed_end,
        S.ATTR_N_EPISODES: len(episodes),
        S.ATTR_N_FAILURES: len(failures),
        S.ATTR_HELDOUT: bool(heldout_words),
        S.ATTR_COMPLETE: False,
    }
    cols = chunk_columns(episodes, failures)
    atomic_write(path, lambda tmp: _fill(tmp, attrs, cols))
    return read_chunk_info(path)


# --- reading and verifying ----------------------------------------------------------------
def content_digest(f: h5py.File) -> str:
    """SHA-256 over the chunk's attributes (but the digest) and every dataset's contents."""
    h = hashlib.sha256()
    for key in sorted(k for k in f.attrs if k not in (S.ATTR_DIGEST, S.ATTR_COMPLETE)):
        h.update(f"{key}={f.attrs[key]!r};".encode())
    names: list[str] = []
    f.visititems(lambda name, obj: names.append(name) if isinstance(obj, h5py.Dataset) else None)
    for name in sorted(names):
        ds = f[name]
        h.update(f"{name}:{ds.shape}:{ds.dtype.str};".encode())
        if h5py.check_string_dtype(ds.dtype) is not None:
            for s in np.asarray(ds.asstr()[()]).reshape(-1):
                b = str(s).encode()
                h.update(len(b).to_bytes(8, "little") + b)
        elif h5py.check_vlen_dtype(ds.dtype) is not None:
            for item in np.asarray(ds[()]).reshape(-1):
                b = np.asarray(item).tobytes()
                h.update(len(b).to_bytes(8, "little") + b)
        else:
            h.update(np.ascontiguousarray(ds[()]).tobytes())
    return h.hexdigest()


def _check(f: h5py.File, path: Path, verify: bool) -> ChunkInfo:
    a = f.attrs
    if a.get(S.ATTR_FORMAT) != S.CHUNK_FORMAT:
        raise CorruptChunkError(f"chunk {path} is not a {S.CHUNK_FORMAT} file")
    if int(a.get(S.ATTR_VERSION, -1)) != S.DATASET_VERSION:
        raise CorruptChunkError(
            f"chunk {path} has dataset version {a.get(S.ATTR_VERSION)}, "
            f"expected {S.DATASET_VERSION}"
        )
    if not bool(a.get(S.ATTR_COMPLETE, False)):
        raise CorruptChunkError(f"chunk {path} has no completion marker")
    start, end = int(a[S.ATTR_SEED_START]), int(a[S.ATTR_SEED_END])
    seeds = np.asarray(f[f"{S.G_EPISODE}/{S.SEED}"][()])
    failed = np.asarray(f[f"{S.G_FAILURE}/{S.SEED}"][()])
    if len(seeds) != int(a[S.ATTR_N_EPISODES]) or len(failed) != int(a[S.ATTR_N_FAILURES]):
        raise CorruptChunkError(f"chunk {path}: episode or failure count differs from its header")
    if sorted([*seeds.tolist(), *failed.tolist()]) != list(range(start, end)):
        raise CorruptChunkError(f"chunk {path}: seeds do not cover [{start}, {end}) exactly once")
    for name in S.SUBTASKS:
        offsets = np.asarray(f[f"{name}/{S.OFFSETS}"][()])
        if len(offsets) != len(seeds) + 1 or int(offsets[-1]) != len(f[f"{name}/{S.STATES}"]):
            raise CorruptChunkError(f"chunk {path}: {name} offsets do not match its arrays")
    digest = str(a.get(S.ATTR_DIGEST, ""))
    if verify and content_digest(f) != digest:
        raise CorruptChunkError(f"chunk {path}: checksum mismatch (contents changed on disk)")
    return ChunkInfo(
        path,
        int(a[S.ATTR_CHUNK_INDEX]),
        start,
        end,
        tuple(int(s) for s in seeds),
        tuple(int(s) for s in failed),
        digest,
        path.stat().st_size,
        bool(a.get(S.ATTR_HELDOUT, False)),
        f"{S.SUBTASKS[0]}/{S.FRAMES_MP4}" in f,
    )


def read_chunk_info(path: Path, verify: bool = False) -> ChunkInfo:
    """Open and check a chunk (header, seed accounting, offsets; `verify`: the checksum too).

    Raises CorruptChunkError naming the file when anything is off.
    """
    f = open_chunk(path)
    try:
        return _check(f, path, verify)
    except CorruptChunkError:
        raise
    except (OSError, KeyError, ValueError, TypeError) as err:
        raise CorruptChunkError(f"chunk {path} is damaged: {type(err).__name__}: {err}") from err
    finally:
        f.close()

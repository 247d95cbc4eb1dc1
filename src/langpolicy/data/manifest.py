"""The dataset directory: manifest.json (version, arguments, status), its lock, assembly."""

from __future__ import annotations

import fcntl
import json
import os
import re
import socket
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from langpolicy.data import schema as S
from langpolicy.data.schema import DatasetError
from langpolicy.data.shards import ChunkInfo, atomic_write_bytes
from langpolicy.errors import InvalidInputError
from langpolicy.provenance import KEY as PROVENANCE
from langpolicy.provenance import provenance
from langpolicy.sim.mjcf import PhysicsConfig
from langpolicy.sim.seeds import validate_seed

CHUNK_RE = re.compile(r"^chunk-(\d{6})\.h5$")
Manifest = dict[str, Any]


@dataclass(frozen=True)
class DatasetArgs:
    """The arguments that define a dataset's contents (workers and shard do not)."""

    seed: int
    episodes: int
    chunk_size: int
    heldout_words: bool = False
    frames: bool = False
    """A camera frame at every step (`generate --frames`)."""

    def __post_init__(self) -> None:
        validate_seed(self.seed)
        for name in ("episodes", "chunk_size"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise InvalidInputError(f"{name} must be an integer >= 1, got {value!r}")

    def chunk_range(self, index: int) -> tuple[int, int]:
        """Seeds [start, end) that chunk `index` attempts when it is whole."""
        start = self.seed + index * self.chunk_size
        return start, start + self.chunk_size

    def chunk_of(self, seed: int) -> int:
        return (seed - self.seed) // self.chunk_size

    def as_dict(self) -> dict[str, Any]:
        out = asdict(self)
        if not self.frames:  # manifests of datasets without frames stay as they were
            del out["frames"]
        return out


def check_chunk(args: DatasetArgs, index: int, info: ChunkInfo) -> None:
    """DatasetError unless the chunk file holds chunk `index` of the dataset `args`."""
    start, end = args.chunk_range(index)
    if info.index != index or info.seed_start != start or not start < info.seed_end <= end:
        raise DatasetError(
            f"chunk {info.path} covers seeds [{info.seed_start}, {info.seed_end}), not chunk "
            f"{index} [{start}, {end}) of this dataset"
        )
    if info.heldout_words != args.heldout_words:
        raise DatasetError(f"chunk {info.path} has heldout_words={info.heldout_words}")
    if info.frames != args.frames and info.n_episodes:
        raise DatasetError(f"chunk {info.path} has frames={info.frames}")


def manifest_path(root: Path) -> Path:
    return root / S.MANIFEST_NAME


def chunk_path(root: Path, index: int) -> Path:
    return root / S.CHUNK_DIR / S.chunk_name(index)


def chunk_files(root: Path) -> dict[int, Path]:
    """Chunk files present under `root/chunks`, by chunk index (temp files excluded)."""
    folder = root / S.CHUNK_DIR
    if not folder.is_dir():
        return {}
    out = {}
    for path in folder.iterdir():
        m = CHUNK_RE.match(path.name)
        if m:
            out[int(m.group(1))] = path
    return dict(sorted(out.items()))


def read_manifest(root: Path) -> Manifest | None:
    """The manifest of `root`, None if there is none; DatasetError if it is not valid JSON."""
    path = manifest_path(root)
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise DatasetError(f"{path} is not a readable manifest: {err}") from err
    if not isinstance(data, dict) or data.get("format") != S.DATASET_FORMAT:
        raise DatasetError(f"{path} is not a {S.DATASET_FORMAT} manifest")
    return data


def load_manifest(root: Path) -> Manifest:
    """The manifest of an existing dataset directory (of this dataset version)."""
    data = read_manifest(root)
    if data is None:
        raise DatasetError(f"{root} is not a dataset directory: no {S.MANIFEST_NAME}")
    check_version(root, data)
    return data


def check_version(root: Path, data: Mapping[str, Any]) -> None:
    version = data.get("dataset_version")
    if version != S.DATASET_VERSION:
        raise DatasetError(
            f"{root} holds dataset version {version!r}; this langpolicy reads and writes "
            f"version {S.DATASET_VERSION}. Use another output directory."
        )


def args_of(data: Mapping[str, Any]) -> DatasetArgs:
    return DatasetArgs(**data["args"])


def check_args(root: Path, data: Mapping[str, Any], args: DatasetArgs) -> None:
    """DatasetError listing every argument that differs from the one the dataset was made with."""
    have = {"frames": False, **dict(data.get("args", {}))}  # "frames" is absent when false
    want = asdict(args)
    diffs = [
        f"{k}: {have.get(k)!r} there, {want[k]!r} asked" for k in want if have.get(k) != want[k]
    ]
    if diffs:
        raise DatasetError(
            f"{root} holds a dataset made with other arguments ({'; '.join(diffs)}). "
            "Re-run with the same arguments to resume it, or choose another --out directory."
        )


def physics_record() -> dict[str, Any]:
    """The physics every episode of a dataset made by this langpolicy is simulated with."""
    return asdict(PhysicsConfig())


def check_physics(root: Path, data: Mapping[str, Any]) -> None:
    """DatasetError unless the dataset was simulated with this langpolicy's physics, so that
    a resumed or merged dataset never mixes chunks of two simulations."""
    have, want = data.get("physics"), physics_record()
    if have == want:
        return
    if have is None:
        why = "its manifest records no physics (it was made before langpolicy recorded it)"
    else:
        diffs = [
            f"{k}: {have.get(k)!r} there, {v!r} here" for k, v in want.items() if have.get(k) != v
        ]
        why = f"it was simulated with other physics ({'; '.join(diffs)})"
    raise DatasetError(
        f"{root}: {why}. Resume it with the langpolicy that made it (its manifest's "
        "provenance), or choose another --out directory."
    )


@contextmanager
def locked(root: Path) -> Iterator[None]:
    """An exclusive lock on the directory (processes of several shards may share it)."""
    with open(root / S.LOCK_NAME, "a+") as handle:
        fcntl.flock(handle.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle.fileno(), fcntl.LOCK_UN)


@contextmanager
def running_alone(root: Path, name: str) -> Iterator[None]:
    """Hold `root/.<name>.lock` for the run; DatasetError if another process holds it."""
    with open(root / f".{name}.lock", "a+") as handle:
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            holder = handle.read().strip() or "pid unknown"
            raise DatasetError(
                f"another process is already generating {name} into {root} ({holder}); "
                "wait for it to end, or stop it and run the same command again to resume"
            ) from None
        handle.seek(0)
        handle.truncate()
        handle.write(f"pid {os.getpid()} on {socket.gethostname()}\n")
        handle.flush()
        try:
            yield
        finally:
            fcntl.flock(handle.fileno(), fcntl.LOCK_UN)


def _write(root: Path, data: Manifest) -> None:
    data["updated"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    atomic_write_bytes(manifest_path(root), (json.dumps(data, indent=2) + "\n").encode())


def new_manifest(args: DatasetArgs) -> Manifest:
    return {
        "format": S.DATASET_FORMAT,
        "dataset_version": S.DATASET_VERSION,
        "args": args.as_dict(),
        "physics": physics_record(),
        "status": "in-progress",
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        PROVENANCE: provenance(),  # of the run that created it
        "shards": {},
        "chunks": {},
    }


def _is_lock(name: str) -> bool:
    return name == S.LOCK_NAME or (name.startswith(".shard-") and name.endswith(".lock"))


def _ours(path: Path) -> bool:
    """A lock file, or the empty chunks folder a starting run has just made."""
    if _is_lock(path.name):
        return True
    return path.name == S.CHUNK_DIR and path.is_dir() and not any(path.iterdir())


def prepare_dir(root: Path, args: DatasetArgs) -> Manifest:
    """Create the dataset directory, or check that an existing one holds this dataset.

    Refuses (DatasetError, nothing touched) a file, a non-empty directory without manifest,
    another dataset version, other arguments, or other physics.
    """
    if root.exists() and not root.is_dir():
        raise DatasetError(f"--out {root} exists and is not a directory")
    data = read_manifest(root) if root.exists() else None
    if data is None:
        if root.exists() and any(not _ours(p) for p in root.iterdir()):
            raise DatasetError(
                f"--out {root} is not empty and holds no {S.MANIFEST_NAME}; refusing to write "
                "a dataset into it"
            )
        root.mkdir(parents=True, exist_ok=True)
        (root / S.CHUNK_DIR).mkdir(exist_ok=True)
        with locked(root):
            data = read_manifest(root)
            if data is None:
                data = new_manifest(args)
                _write(root, data)
    check_version(root, data)
    check_args(root, data, args)
    check_physics(root, data)
    (root / S.CHUNK_DIR).mkdir(exist_ok=True)
    return data


def update_manifest(root: Path, change: Callable[[Manifest], None]) -> Manifest:
    """Read-modify-write the manifest under the directory lock."""
    with locked(root):
        for stale in root.glob(f".{S.MANIFEST_NAME}{S.TMP_MARKER}*"):
            stale.unlink(missing_ok=True)  # writers hold the lock, so these are dead
        data = load_manifest(root)
        change(data)
        _write(root, data)
        return data


def chunk_entry(info: ChunkInfo, root: Path, shard: str) -> dict[str, Any]:
    return {
        "status": "done",
        "file": str(info.path.relative_to(root)),
        "seed_start": info.seed_start,
        "seed_end": info.seed_end,
        "episodes": info.n_episodes,
        "failures": info.n_failures,
        "bytes": info.bytes,
        "sha256": info.digest,
        "shard": shard,
    }


@dataclass(frozen=True)
class Assembly:
    """Which chunks make up the dataset: the first `episodes` kept seeds in seed order."""

    complete: bool
    used: tuple[tuple[ChunkInfo, int], ...]  # (chunk, how many of its first episodes count)
    episodes: int
    failures: int
    last_seed: int | None
    reason: str = ""


def assemble(args: DatasetArgs, infos: Mapping[int, ChunkInfo]) -> Assembly:
    """Walk chunks 0, 1, ... until `args.episodes` kept episodes; say what is missing if not."""
    used: list[tuple[ChunkInfo, int]] = []
    total = failures = 0
    last: int | None = None
    index = 0
    while total < args.episodes:
        info = infos.get(index)
        if info is None:
            reason = f"chunk {index} (seeds from {args.chunk_range(index)[0]}) is missing"
            return Assembly(False, tuple(used), total, failures, last, reason)
        take = min(info.n_episodes, args.episodes - total)
        total += take
        if take:
            last = info.seeds[take - 1]
        cut = last if total >= args.episodes and last is not None else info.seed_end
        failures += sum(1 for s in info.failure_seeds if s < cut)
        used.append((info, take))
        if total < args.episodes and info.seed_end < args.chunk_range(index)[1]:
            reason = f"chunk {index} stops at seed {info.seed_end} and must be extended"
            return Assembly(False, tuple(used), total, failures, last, reason)
        index += 1
    return Assembly(True, tuple(used), total, failures, last)


def record_assembly(data: Manifest, asm: Assembly, root: Path) -> None:
    """Store the assembly's result in the manifest (status, counts, the chunks used)."""
    data["status"] = "complete" if asm.complete else "incomplete"
    data["episodes"] = asm.episodes
    data["failures"] = asm.failures
    data["last_seed"] = asm.last_seed
    data["reason"] = asm.reason
    data["used"] = [
        {
            "index": info.index,
            "file": str(info.path.relative_to(root)),
            "episodes_used": take,
            "sha256": info.digest,
        }
        for info, take in asm.used
    ]

"""Dataset generation: worker processes, the seed schedule, resume and sharding, merge."""

from __future__ import annotations

import contextlib
import os
import socket
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from tqdm import tqdm

from langpolicy.constants import MAX_SEED, TEST_SEED_START
from langpolicy.data import schema as S
from langpolicy.data.columns import read_records
from langpolicy.data.manifest import (
    Assembly,
    DatasetArgs,
    Manifest,
    assemble,
    check_chunk,
    chunk_entry,
    chunk_files,
    chunk_path,
    prepare_dir,
    record_assembly,
    running_alone,
    update_manifest,
)
from langpolicy.data.record import build_episode, make_env
from langpolicy.data.schema import DatasetError, EpisodeRecord, FailureRecord
from langpolicy.data.shards import ChunkInfo, read_chunk_info, write_chunk
from langpolicy.errors import InvalidInputError, LangPolicyError
from langpolicy.parallel import Backend, Job, Pool, connect, current_backend, open_pool
from langpolicy.sim.seeds import SPLIT_RANGES

Result = EpisodeRecord | FailureRecord


@dataclass(frozen=True)
class ShardSpec:
    """Shard `index` of `count` (0-based) owns the chunks c with c % count == index."""

    index: int = 0
    count: int = 1

    def __post_init__(self) -> None:
        if not (isinstance(self.count, int) and self.count >= 1):
            raise InvalidInputError(f"shard count must be an integer >= 1, got {self.count!r}")
        if not (isinstance(self.index, int) and 0 <= self.index < self.count):
            raise InvalidInputError(
                f"shard index must be in [0, {self.count - 1}] for {self.count} shards, "
                f"got {self.index!r}"
            )

    def owns(self, chunk: int) -> bool:
        return chunk % self.count == self.index

    def __str__(self) -> str:
        return f"{self.index}/{self.count}"


def parse_shard(text: str) -> ShardSpec:
    """Parse ``i/n`` (0-based: 0/4 .. 3/4); InvalidInputError names the text and the form."""
    parts = text.strip().split("/")
    if len(parts) != 2 or not all(p.strip().isdigit() for p in parts):
        raise InvalidInputError(f"shard must look like i/n (e.g. 0/4), got {text!r}")
    index, count = (int(p) for p in parts)
    if count < 1 or index >= count:
        raise InvalidInputError(f"shard i/n needs 0 <= i < n and n >= 1, got {text!r}")
    return ShardSpec(index, count)


@dataclass(frozen=True)
class GenerateConfig:
    """What `generate` makes: the first `episodes` seeds >= `seed` whose expert succeeds."""

    out: Path
    episodes: int
    seed: int = 0
    workers: int = 1
    shard: ShardSpec = field(default_factory=ShardSpec)
    chunk_size: int = 50
    allow_test_seeds: bool = False
    heldout_words: bool = False
    progress: bool = True
    backend: Backend | None = None
    """Where the episodes are built (langpolicy.parallel); None: current_backend()."""
    frames: bool = False
    """Record the camera before every command (docs/dataset.md: "Frames")."""

    def __post_init__(self) -> None:
        if isinstance(self.workers, bool) or not isinstance(self.workers, int) or self.workers < 1:
            raise InvalidInputError(f"workers must be an integer >= 1, got {self.workers!r}")
        self.args  # noqa: B018 - validates seed, episodes, chunk_size
        check_seed_allowed(self.seed, self.allow_test_seeds)
        check_seed_allowed(self.seed + self.episodes - 1, self.allow_test_seeds)

    @property
    def args(self) -> DatasetArgs:
        return DatasetArgs(
            self.seed, self.episodes, self.chunk_size, self.heldout_words, self.frames
        )


def check_seed_allowed(seed: int, allow_test_seeds: bool = False) -> None:
    """DatasetError for a test seed (unless allowed) or a seed past MAX_SEED."""
    if seed > MAX_SEED:
        raise DatasetError(f"seed {seed} is past the largest seed {MAX_SEED}")
    if seed >= TEST_SEED_START and not allow_test_seeds:
        ranges = ", ".join(f"{k} [{a}, {b})" for k, (a, b) in SPLIT_RANGES.items())
        raise DatasetError(
            f"seed {seed} is a test seed: seeds >= {TEST_SEED_START} are held out for testing "
            f"({ranges}); generate refuses them unless --allow-test-seeds is given"
        )


@dataclass(frozen=True)
class GenerateResult:
    """What one `generate` call did and where the dataset stands."""

    out: Path
    complete: bool
    episodes: int
    failures: int
    attempted: int
    new_failures: int
    chunks_written: tuple[int, ...]
    chunks_redone: tuple[int, ...]
    wall_s: float
    reason: str = ""


# --- workers ------------------------------------------------------------------------------
def _worker_init(heldout_words: bool, frames: bool = False) -> dict[str, Any]:
    return {"env": make_env(), "heldout": heldout_words, "frames": frames}


def _safe_build(seed: int, env: Any, heldout_words: bool, frames: bool = False) -> Result:
    try:
        return build_episode(seed, env, heldout_words, frames=frames)
    except LangPolicyError as err:  # a bad seed is a failed attempt, not a crashed dataset
        return FailureRecord(seed, "error", f"{type(err).__name__}: {err}", False, False)


def _worker_run(state: dict[str, Any], seed: int) -> Result:
    return _safe_build(seed, state["env"], bool(state["heldout"]), bool(state["frames"]))


class _Runner:
    """Runs seeds in-process (local, workers == 1), on worker processes (langpolicy.workers:
    a worker that dies stops the run with an error naming it; Ctrl-C reaches this process
    alone; no worker outlives it) or as Ray tasks (langpolicy.parallel: a task whose worker
    dies is run again)."""

    def __init__(
        self, workers: int, heldout_words: bool, backend: Backend, frames: bool = False
    ) -> None:
        self.heldout = heldout_words
        self.frames = frames
        self.queue: list[int] = []
        self.env: Any = None
        self.pool: Pool | None = None
        if workers > 1 or not backend.is_local:
            job = Job(_worker_init, (heldout_words, frames), _worker_run, "generate worker")
            self.pool = open_pool(backend, workers, job)
        self.window = 1 if self.pool is None else self.pool.window

    def submit(self, seed: int) -> None:
        if self.pool is None:
            self.queue.append(seed)
        else:
            self.pool.submit(seed, seed)

    @property
    def busy(self) -> int:
        return len(self.queue) if self.pool is None else self.pool.busy

    def results(self) -> list[tuple[int, Result]]:
        if self.pool is None:
            if self.env is None:
                self.env = make_env()
            seed = self.queue.pop(0)
            return [(seed, _safe_build(seed, self.env, self.heldout, self.frames))]
        seed, rec = self.pool.next_result()
        return [(int(seed), rec)]

    def close(self) -> None:
        if self.pool is not None:
            self.pool.close()
        if self.env is not None:
            self.env.close()


# --- the schedule -------------------------------------------------------------------------
@dataclass
class _Pending:
    index: int
    start: int
    end: int
    records: dict[int, Result] = field(default_factory=dict)


def _scan(cfg: GenerateConfig, root: Path) -> tuple[dict[int, ChunkInfo], list[int]]:
    """Verify every chunk present (checksum included); corrupt ones this shard owns are redone."""
    args, known, corrupt = cfg.args, {}, []
    for index, path in chunk_files(root).items():
        try:
            info = read_chunk_info(path, verify=True)
            check_chunk(args, index, info)
            known[index] = info
        except DatasetError as err:
            owner = "it will be redone" if cfg.shard.owns(index) else "another shard owns it"
            print(f"generate: {err}; {owner}", file=sys.stderr)
            corrupt.append(index)
    for path in (root / S.CHUNK_DIR).glob(f".chunk-*{S.TMP_MARKER}*"):
        if cfg.shard.owns(int(path.name[len(".chunk-") :][:6])):
            path.unlink(missing_ok=True)  # left by a killed run of this shard
    return known, [c for c in corrupt if cfg.shard.owns(c)]


def _own_share(args: DatasetArgs, shard: ShardSpec) -> int:
    total, index = 0, 0
    while index * args.chunk_size < args.episodes:
        if shard.owns(index):
            total += min(args.chunk_size, args.episodes - index * args.chunk_size)
        index += 1
    return total


def generate(cfg: GenerateConfig) -> GenerateResult:
    """Generate (or resume) the dataset in `cfg.out`; see docs/dataset.md for the design.

    Raises DatasetError when another process already runs this shard into `cfg.out`, and
    BackendError (before anything is written) when the Ray backend cannot run.
    """
    cfg = replace(cfg, backend=cfg.backend or current_backend())
    if cfg.backend is not None and not cfg.backend.is_local:
        connect(cfg.backend)
    prepare_dir(Path(cfg.out), cfg.args)
    shard = cfg.shard
    with running_alone(Path(cfg.out), f"shard-{shard.index}-of-{shard.count}"):
        try:
            return _generate(cfg)
        except KeyboardInterrupt:
            raise KeyboardInterrupt(
                f"the chunks written are kept in {cfg.out} (manifest: interrupted); run the "
                "same command again to resume"
            ) from None


def _generate(cfg: GenerateConfig) -> GenerateResult:
    t0 = time.perf_counter()
    root, args, shard = Path(cfg.out), cfg.args, cfg.shard
    known, redo = _scan(cfg, root)
    me = str(shard)
    backend = cfg.backend or current_backend()  # set by generate()

    def start_shard(data: Manifest) -> None:
        data["shards"][me] = {
            "status": "running",
            "workers": cfg.workers,
            "backend": backend.kind,
            "host": socket.gethostname(),
            "pid": os.getpid(),
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        }
        for c in redo:
            data["chunks"].setdefault(f"{c:06d}", {})["status"] = "corrupt"

    update_manifest(root, start_shard)
    bar = tqdm(
        total=args.episodes if shard.count == 1 else _own_share(args, shard),
        disable=not cfg.progress,
        unit="ep",
        desc=f"generate {root.name}" + (f" shard {me}" if shard.count > 1 else ""),
        dynamic_ncols=True,
    )
    runner = _Runner(cfg.workers, cfg.heldout_words, backend, cfg.frames)
    pending: dict[int, _Pending] = {}
    written: list[int] = []
    attempted = new_failures = 0
    upper = 0  # most episodes the seeds considered so far can give
    seed = args.seed
    status = "interrupted"
    error = ""

    def flush(p: _Pending, end: int) -> None:
        eps = [r for r in p.records.values() if isinstance(r, EpisodeRecord)]
        fails = [r for r in p.records.values() if isinstance(r, FailureRecord)]
        path = chunk_path(root, p.index)
        info = write_chunk(path, p.index, p.start, end, eps, fails, args.heldout_words)
        known[p.index] = info
        written.append(p.index)
        update_manifest(
            root, lambda d: d["chunks"].__setitem__(f"{p.index:06d}", chunk_entry(info, root, me))
        )

    try:
        while True:
            while upper < args.episodes and runner.busy < runner.window:
                index = args.chunk_of(seed)
                start, end = args.chunk_range(index)
                info = known.get(index)
                if index not in pending and info is not None and seed < info.seed_end:
                    upper += info.n_episodes
                    if shard.owns(index):
                        bar.update(min(info.n_episodes, max(0, bar.total - bar.n)))
                    seed = info.seed_end
                    continue
                if not shard.owns(index):
                    upper += end - seed  # another shard's seeds: assume they all succeed
                    seed = end
                    continue
                check_seed_allowed(seed, cfg.allow_test_seeds)
                if index not in pending:
                    p = pending[index] = _Pending(index, start, end)
                    if info is not None:  # a partial chunk (from a shard) is extended
                        old_eps, old_fails = read_records(info.path)
                        old: list[Result] = [*old_eps, *old_fails]
                        p.records.update({r.seed: r for r in old})
                runner.submit(seed)
                attempted += 1
                upper += 1
                seed += 1
            if runner.busy == 0:
                break
            for done_seed, rec in runner.results():
                p = pending[args.chunk_of(done_seed)]
                p.records[done_seed] = rec
                if isinstance(rec, FailureRecord):
                    upper -= 1
                    new_failures += 1
                else:
                    bar.update(1)
                bar.set_postfix(failures=new_failures, chunks=len(written), refresh=False)
            for p in list(pending.values()):
                if seed >= p.end and len(p.records) == p.end - p.start:
                    flush(pending.pop(p.index), p.end)
        for p in list(pending.values()):  # the last chunk stops at the last seed needed
            flush(pending.pop(p.index), min(seed, p.end))
        status = "done"
    except BaseException as err:
        error = "interrupted (Ctrl-C)" if isinstance(err, KeyboardInterrupt) else str(err)
        raise
    finally:
        runner.close()
        bar.close()
        try:
            asm = _finish(root, args, known, me, status, written, error)
        except Exception:
            if status == "done":
                raise
    return GenerateResult(
        root,
        asm.complete,
        asm.episodes,
        asm.failures,
        attempted,
        new_failures,
        tuple(written),
        tuple(c for c in redo if c in written),
        time.perf_counter() - t0,
        asm.reason,
    )


def _finish(
    root: Path,
    args: DatasetArgs,
    known: dict[int, ChunkInfo],
    me: str,
    status: str,
    written: list[int],
    error: str = "",
) -> Assembly:
    for index, path in chunk_files(root).items():
        if index not in known:
            with contextlib.suppress(DatasetError):  # written meanwhile by another shard
                known[index] = read_chunk_info(path)
    asm = assemble(args, known)

    def finish(data: Manifest) -> None:
        data["shards"][me].update(status=status, chunks_written=written)
        if error:
            data["shards"][me]["error"] = error
        else:
            data["shards"][me].pop("error", None)
        record_assembly(data, asm, root)

    update_manifest(root, finish)
    return asm

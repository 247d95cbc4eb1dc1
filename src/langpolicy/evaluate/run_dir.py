"""An evaluation's output directory: DIR/run.json (the arguments that define its results),
DIR/episodes.jsonl and DIR/skipped.jsonl (journals appended as each episode finishes, read back
on resume), DIR/metrics.json, and DIR/.lock (held by the one process writing there)."""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import json
import os
import socket
from pathlib import Path
from typing import Any, Final

from langpolicy.atomic import replace_with
from langpolicy.errors import InvalidInputError, LangPolicyError
from langpolicy.evaluate.metrics import summarize

RUN_NAME: Final[str] = "run.json"
EPISODES_NAME: Final[str] = "episodes.jsonl"
SKIPPED_NAME: Final[str] = "skipped.jsonl"
METRICS_NAME: Final[str] = "metrics.json"
LOCK_NAME: Final[str] = ".lock"
RUN_FORMAT: Final[str] = "langpolicy-evaluation"
FLAGS: Final[dict[str, str]] = {
    "model": "--model",
    "model_sha256": "--model (the file's contents)",
    "perception": "--perception",
    "detector": "--detector",
    "detector_sha256": "--detector (the file's contents)",
    "mode": "--mode",
    "heldout_words": "--heldout-words",
    "illumination": "--illumination",
    "push": "--push",
    "expert_filter": "--no-expert-filter",
    "expert": "expert",
    "video": "--video",
    "validation": "--validation",
    "seed": "--seed",
    "episodes": "--episodes",
    "tasks": "--tasks (the episodes it gives)",
    "grounding": "--grounding",
    "grounder_sha256": "the grounder (the shipped file's contents)",
    "policy": "--policy",
    "policy_args": "--policy-arg",
}


class EvaluationError(LangPolicyError):
    """The output directory cannot hold this evaluation, or writing to it failed."""


def sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def check_out_dir(out: str | Path) -> Path:
    """InvalidInputError for an --out that exists and is not a directory (before any work)."""
    d = Path(out)
    if d.exists() and not d.is_dir():
        raise InvalidInputError(f"--out {d} exists and is not a directory")
    return d


def _write_error(path: Path, err: OSError) -> EvaluationError:
    code = errno.errorcode.get(err.errno or 0, "") if err.errno else ""
    return EvaluationError(
        f"writing {path} failed ({code or type(err).__name__}: {err.strerror or err}); "
        "the episodes finished before are kept, run the same command again to resume"
    )


def _atomic_text(path: Path, text: str) -> None:
    try:
        replace_with(path, text.encode())
    except OSError as err:
        raise _write_error(path, err) from None


def _parse_record(line: bytes) -> dict[str, Any]:
    obj = json.loads(line.decode())
    if (
        not isinstance(obj, dict)
        or isinstance(obj.get("index"), bool)
        or not isinstance(obj.get("index"), int)
    ):
        raise ValueError("not an episode record with an index")
    return obj


def read_journal(path: Path) -> list[dict[str, Any]]:
    """The records of a journal, one a line. A torn last line (a write cut by a kill) is cut
    off, so its episode runs again; a damaged line before it is an error naming the line."""
    if not path.is_file():
        return []
    try:
        data = path.read_bytes()
    except OSError as err:
        raise EvaluationError(f"cannot read {path}: {err.strerror}") from None
    end = data.rfind(b"\n") + 1
    records = []
    for number, line in enumerate(data[:end].split(b"\n")[:-1], start=1):
        if not line.strip():
            continue
        try:
            records.append(_parse_record(line))
        except (UnicodeDecodeError, ValueError) as err:
            raise EvaluationError(
                f"{path}:{number} is damaged ({err}); remove that line to resume, or choose "
                "another --out directory"
            ) from None
    if end < len(data):
        try:
            with open(path, "r+b") as fh:
                fh.truncate(end)
        except OSError as err:
            raise _write_error(path, err) from None
    return records


class RunDir:
    """DIR/run.json (the arguments), DIR/episodes.jsonl and DIR/skipped.jsonl (one line per
    finished episode or skipped seed, appended as each finishes), DIR/metrics.json."""

    def __init__(self, out: Path, arguments: dict[str, Any]) -> None:
        self.root = out
        self.episodes = out / EPISODES_NAME
        self.skipped = out / SKIPPED_NAME
        self.done: dict[int, dict[str, Any]] = {}
        self._lock: Any = None
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise _write_error(out, err) from None
        self._take_lock()
        try:
            self._open(arguments)
        except BaseException:
            self.close()
            raise

    def _take_lock(self) -> None:
        """Hold DIR/.lock (with this process's id in it) for the run."""
        path = self.root / LOCK_NAME
        try:
            handle = open(path, "a+")  # noqa: SIM115 - held until close()
        except OSError as err:
            raise _write_error(path, err) from None
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            holder = handle.read().strip() or "unknown"
            handle.close()
            raise EvaluationError(
                f"another evaluation (pid {holder}) is writing into {self.root}; wait for it "
                "to end or choose another --out directory"
            ) from None
        handle.seek(0)
        handle.truncate()
        handle.write(f"{os.getpid()} on {socket.gethostname()}\n")
        handle.flush()
        self._lock = handle

    def close(self) -> None:
        if self._lock is not None:
            fcntl.flock(self._lock.fileno(), fcntl.LOCK_UN)
            self._lock.close()
            self._lock = None

    def _open(self, arguments: dict[str, Any]) -> None:
        out = self.root
        run = out / RUN_NAME
        if run.is_file():
            try:
                have = json.loads(run.read_text())
                if not isinstance(have, dict) or have.get("format") != RUN_FORMAT:
                    raise ValueError(f"not a {RUN_FORMAT} file")
            except (OSError, UnicodeDecodeError, ValueError) as err:
                raise EvaluationError(
                    f"{run} is not readable ({err}); use another --out directory"
                ) from None
            _check_same(out, dict(have.get("arguments", {})), arguments)
            for path in (self.skipped, self.episodes):
                for rec in read_journal(path):
                    self.done[int(rec["index"])] = rec
            return
        if any((out / name).exists() for name in (EPISODES_NAME, METRICS_NAME, SKIPPED_NAME)):
            raise EvaluationError(
                f"--out {out} holds results without {RUN_NAME} (of an earlier langpolicy or "
                "another tool); refusing to overwrite them: choose another --out directory"
            )
        _atomic_text(run, json.dumps({"format": RUN_FORMAT, "arguments": arguments}, indent=2))

    def append(self, rec: dict[str, Any]) -> None:
        """One finished record, as one write of one line, flushed to disk."""
        path = self.skipped if rec.get("skipped") else self.episodes
        line = (json.dumps(rec) + "\n").encode()
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        except OSError as err:
            raise _write_error(path, err) from None
        try:
            size = os.fstat(fd).st_size
            view = memoryview(line)
            while view:  # a short write is followed by one that raises (ENOSPC, EFBIG)
                view = view[os.write(fd, view) :]
            os.fsync(fd)
        except OSError as err:
            with contextlib.suppress(OSError):
                os.ftruncate(fd, size)  # no part of the line stays: the journal is whole
            raise _write_error(path, err) from None
        finally:
            os.close(fd)
        self.done[int(rec["index"])] = rec

    def finish(self, kept: list[dict[str, Any]], meta: dict[str, Any]) -> dict[str, Any]:
        """episodes.jsonl rewritten with the kept episodes in seed order, then the metrics
        computed from it; returns {"metrics", "episodes"}."""
        _atomic_text(self.episodes, "".join(json.dumps(e) + "\n" for e in kept))
        episodes = read_journal(self.episodes)
        metrics = summarize(episodes) | meta
        _atomic_text(self.root / METRICS_NAME, json.dumps(metrics, indent=2))
        return {"metrics": metrics, "episodes": episodes}


def _check_same(out: Path, have: dict[str, Any], want: dict[str, Any]) -> None:
    diffs = [
        f"{FLAGS.get(k, k)}: {have.get(k)!r} there, {want[k]!r} asked"
        for k in want
        if have.get(k) != want[k]
    ]
    if diffs:
        raise EvaluationError(
            f"--out {out} holds the results of an evaluation with other arguments "
            f"({'; '.join(diffs)}). Run with the same arguments to resume it, or choose "
            "another --out directory."
        )


def write_results(result: dict[str, Any], out: str | Path) -> None:
    """DIR/metrics.json and DIR/episodes.jsonl, written atomically."""
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    tmp = d / "metrics.json.tmp"
    tmp.write_text(json.dumps(result["metrics"], indent=2))
    tmp.replace(d / "metrics.json")
    tmp = d / "episodes.jsonl.tmp"
    tmp.write_text("".join(json.dumps(e) + "\n" for e in result["episodes"]))
    tmp.replace(d / "episodes.jsonl")

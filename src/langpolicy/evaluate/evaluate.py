"""Evaluate a policy over many scenes in closed loop, in parallel; write the metrics."""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import json
import os
import socket
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
from tqdm import tqdm

from langpolicy.errors import InvalidInputError, LangPolicyError, unknown
from langpolicy.evaluate.metrics import joint_mae, summarize
from langpolicy.evaluate.tasks import TaskSpec, resolve
from langpolicy.parallel import Backend, Job, connect, current_backend, open_pool

MODES: Final[tuple[str, ...]] = ("cl", "gt")
__all__ = [
    "EvalSettings",
    "EvaluationError",
    "evaluate_seeds",
    "print_table",
    "summarize",
    "write_results",
]


@dataclass(frozen=True)
class EvalSettings:
    """How every episode of an evaluation runs."""

    model: str
    perception: str = "oracle"
    detector: str | None = None
    mode: str = "cl"
    """"cl": the policy gets the simulated state; "gt": the demonstration's recorded states."""
    heldout_words: bool = False
    illumination: bool = False
    push: bool = False
    expert_filter: bool = True
    """Skip seeds whose expert demonstration fails (they are counted)."""
    expert: bool = True
    """Run the expert's demonstration of each task (MAE, GT mode) even without the filter."""
    video_dir: str | None = None
    grounding: str = "instruction"
    """RunnerConfig.grounding: "instruction" (the default), "check" or "off"."""
    device: str = "cpu"
    """Where the policy acts (langpolicy.device); not part of the run's arguments."""

    def __post_init__(self) -> None:
        from langpolicy.evaluate.runner import GROUNDING_MODES

        if self.grounding not in GROUNDING_MODES:
            raise unknown("grounding mode", self.grounding, GROUNDING_MODES)
        if self.mode not in MODES:
            raise unknown("mode", self.mode, MODES)
        if self.mode == "gt" and not self.expert_filter:
            raise InvalidInputError(
                "--mode gt feeds the expert demonstration's states, so it needs seeds whose "
                "demonstration succeeds; drop --no-expert-filter"
            )


@dataclass(frozen=True)
class EpisodeItem:
    index: int
    spec: TaskSpec
    name: str


class _Evaluator:
    """One process's policy, runner config and perception; runs one episode per call."""

    def __init__(self, settings: EvalSettings) -> None:
        from langpolicy.device import policy_on
        from langpolicy.evaluate.perception import make_perception
        from langpolicy.evaluate.runner import RunnerConfig
        from langpolicy.policy.checkpoint import extra_info, load_policy
        from langpolicy.sim.variation import Push

        self.settings = settings
        self.policy = policy_on(load_policy(settings.model), settings.device)
        make_perception(settings.perception, np.random.default_rng(0), settings.detector)
        extra = extra_info(settings.model)
        self.cfg = RunnerConfig(
            max_pick_steps=int(extra.get("max_pick_steps", 250)),
            max_pour_steps=int(extra.get("max_pour_steps", 320)),
            lighting="heldout" if settings.illumination else None,
            push=Push() if settings.push else None,
            grounding=settings.grounding,  # type: ignore[arg-type]
        )
        self._check_grounder()

    def _check_grounder(self) -> None:
        """Load the grounder the runner will use (if any) now, so a missing or damaged one
        is one error before any episode or worker starts."""
        if getattr(self.cfg, "grounding", "off") == "off":
            return
        from langpolicy.grounding.parser import load_grounder

        load_grounder()

    def run(self, item: EpisodeItem) -> dict[str, Any]:
        from langpolicy.evaluate.perception import make_perception
        from langpolicy.evaluate.runner import STREAM_EVAL_ORDER, run_episode
        from langpolicy.expert.rollout import run_expert
        from langpolicy.sim.seeds import stream
        from langpolicy.viz.video import EpisodeFilm

        s = self.settings
        task = resolve(item.spec, s.heldout_words)
        seed = task.scene.seed
        demo = None
        if s.expert or s.expert_filter or s.mode == "gt":
            demo = run_expert(task.scene, record_images=False)
            if s.expert_filter and not demo.success:
                return {"index": item.index, "seed": seed, "skipped": True}
        perception = make_perception(s.perception, stream(seed, STREAM_EVAL_ORDER), s.detector)
        film = (
            EpisodeFilm({"pick": task.pick_text, "pour": task.pour_text}) if s.video_dir else None
        )
        gt = (
            None
            if s.mode == "cl" or demo is None
            else {"pick": demo.pick.states, "pour": demo.pour.states}
        )
        outcome = run_episode(
            self.policy,
            task.scene,
            perception,
            pick_text=task.pick_text,
            pour_text=task.pour_text,
            cfg=self.cfg,
            observer=film,
            gt_states=gt,
            judge="scene",  # the task is known: judge against it, not the grounding
        )
        mae: dict[str, float | None] = {"pick": None, "pour": None}
        if demo is not None and demo.success:
            mae["pick"] = joint_mae(outcome.pick.states, demo.pick.states)
            if outcome.pour is not None:
                mae["pour"] = joint_mae(outcome.pour.states, demo.pour.states)
        record = outcome.to_json()
        record.update(
            index=item.index,
            perception=perception.name,
            pick_features=task.pick_features,
            pour_features=task.pour_features,
            expert_success=None if demo is None else demo.success,
            mae=mae,
        )
        if film is not None and s.video_dir is not None and film.frames:
            path = Path(s.video_dir) / f"{item.name}.mp4"
            film.write(path)
            record["video"] = str(path)
        return record


def _init_process(settings: EvalSettings) -> _Evaluator:
    import torch

    torch.set_num_threads(1)
    return _Evaluator(settings)


def _run_item(evaluator: _Evaluator, item: EpisodeItem) -> dict[str, Any]:
    return evaluator.run(item)


@contextmanager
def _runner(
    settings: EvalSettings, workers: int, local: _Evaluator, backend: Backend
) -> Iterator[Any]:
    """A function mapping items to records (unordered): in process (`local`, loaded by the
    caller, which checked the model and the detector so), on worker processes, or as Ray
    tasks (langpolicy.parallel)."""
    if workers == 1 and backend.is_local:
        yield lambda items: map(local.run, items)
        return
    os.environ.setdefault("MUJOCO_GL", "egl")
    job = Job(_init_process, (settings,), _run_item, "evaluation worker")
    with open_pool(backend, workers, job) as pool:
        yield lambda items: (rec for _, rec in pool.map_unordered((i.index, i) for i in items))


# --- the output directory: the arguments, the episodes as they finish, the metrics ----------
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
}


class EvaluationError(LangPolicyError):
    """The output directory cannot hold this evaluation, or writing to it failed."""


def _sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def run_arguments(
    settings: EvalSettings,
    start: int,
    episodes: int,
    allow_validation: bool,
    tasks: Sequence[TaskSpec] | None,
) -> dict[str, Any]:
    """What defines an evaluation's results (not --workers): a rerun with equal arguments
    resumes the directory, other arguments are refused."""
    detector = None
    if settings.perception == "detector":
        from langpolicy.perception.detector import SHIPPED_DETECTOR

        detector = Path(settings.detector) if settings.detector else SHIPPED_DETECTOR
    task_digest = None
    if tasks is not None:
        rows = json.dumps([vars(t) for t in tasks], sort_keys=True).encode()
        task_digest = hashlib.sha256(rows).hexdigest()
    return {
        "model": str(Path(settings.model).resolve()),
        "model_sha256": _sha256(settings.model),
        "perception": settings.perception,
        "detector": None if detector is None else str(detector.resolve()),
        "detector_sha256": _sha256(detector) if detector and detector.is_file() else None,
        "mode": settings.mode,
        "heldout_words": settings.heldout_words,
        "illumination": settings.illumination,
        "push": settings.push,
        "expert_filter": settings.expert_filter,
        "expert": settings.expert,
        "video": settings.video_dir is not None,
        "validation": allow_validation,
        "seed": None if tasks is not None else start,
        "episodes": None if tasks is not None else episodes,
        "tasks": task_digest,
        "grounding": settings.grounding,
        "grounder_sha256": None if settings.grounding == "off" else _grounder_sha256(),
    }


def _grounder_sha256() -> str:
    from langpolicy.grounding.parser import SHIPPED_GROUNDER

    return _sha256(SHIPPED_GROUNDER)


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
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "w") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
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


def _read_journal(path: Path) -> list[dict[str, Any]]:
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


class _RunDir:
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
                for rec in _read_journal(path):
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
        episodes = _read_journal(self.episodes)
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


def evaluate_seeds(
    model: str | Path,
    start: int,
    episodes: int,
    *,
    workers: int = 1,
    perception: str = "oracle",
    detector: str | Path | None = None,
    mode: str = "cl",
    heldout_words: bool = False,
    illumination: bool = False,
    push: bool = False,
    allow_validation: bool = False,
    expert_filter: bool = True,
    expert: bool = True,
    tasks: Sequence[TaskSpec] | None = None,
    video_dir: str | Path | None = None,
    progress: bool = True,
    out: str | Path | None = None,
    grounding: str = "instruction",
    backend: Backend | None = None,
    device: str = "cpu",
) -> dict[str, Any]:
    """Episodes on the first `episodes` seeds from `start` whose expert demonstration
    succeeds (skipped seeds are counted), or on the given `tasks` (one episode each, the
    same filter applies); test seeds only, unless `allow_validation` admits validation
    seeds for model selection. Returns {"metrics", "episodes"}.

    With `out`, every finished episode is appended to OUT/episodes.jsonl at once (skipped
    seeds to OUT/skipped.jsonl), the metrics are computed from that file into
    OUT/metrics.json, and a rerun with the same arguments resumes (finished seeds are not
    run again); other arguments are refused, naming the one that differs. Ctrl-C keeps what
    finished (KeyboardInterrupt, with a message saying so). `backend` (default:
    langpolicy.parallel.current_backend()) runs the episodes; the results do not depend on it."""
    backend = backend or current_backend()
    out_dir = None if out is None else check_out_dir(out)
    settings = EvalSettings(
        str(model),
        perception,
        None if detector is None else str(detector),
        mode,
        heldout_words,
        illumination,
        push,
        expert_filter,
        expert,
        None if video_dir is None else str(video_dir),
        grounding,
        device,
    )
    if workers < 1 or episodes < 1:
        raise InvalidInputError(f"workers and episodes must be >= 1, got {workers}, {episodes}")
    seeds = [t.seed for t in tasks] if tasks is not None else [start]
    for seed in seeds:
        _check_seed(seed, allow_validation)
    if tasks is not None and not tasks:
        raise InvalidInputError("tasks is empty; give at least one episode")
    if not Path(settings.model).is_file():
        raise InvalidInputError(f"no policy at {settings.model}")
    # model and detector loaded and checked here, before any directory or worker
    local = _Evaluator(settings)
    if not backend.is_local:
        connect(backend)
    run_dir = None
    if out_dir is not None:
        args = run_arguments(settings, start, episodes, allow_validation, tasks)
        run_dir = _RunDir(out_dir, args)
    done: dict[int, dict[str, Any]] = run_dir.done if run_dir is not None else {}
    want_total = len(tasks) if tasks is not None else episodes
    kept_before = len(_select(done, start, episodes, tasks, partial=True)[0])
    bar = tqdm(
        total=want_total,
        initial=min(kept_before, want_total),
        desc="evaluate",
        unit="ep",
        disable=not progress,
    )

    def record(rec: dict[str, Any]) -> None:
        if run_dir is not None:
            run_dir.append(rec)
        else:
            done[int(rec["index"])] = rec
        if rec.get("skipped"):
            bar.set_postfix(skipped=sum(bool(r.get("skipped")) for r in done.values()))
        elif bar.n < want_total:
            bar.update(1)

    # in one process, the loop runs what it needs
    speculate = expert_filter and (workers > 1 or not backend.is_local)
    try:
        try:
            if tasks is not None:
                items = [
                    EpisodeItem(i, t, f"{t.seed}-line{i + 1}")
                    for i, t in enumerate(tasks)
                    if i not in done
                ]
                if items:
                    with _runner(settings, workers, local, backend) as run_items:
                        for rec in run_items(items):
                            record(rec)
            else:
                batch = _next_seeds(done, start, episodes, speculate)
                if batch:
                    with _runner(settings, workers, local, backend) as run_items:
                        while batch:
                            items = [EpisodeItem(s - start, TaskSpec(s), str(s)) for s in batch]
                            for rec in run_items(items):
                                record(rec)
                            batch = _next_seeds(done, start, episodes, speculate)
        except KeyboardInterrupt:
            bar.close()
            if run_dir is None:
                raise KeyboardInterrupt("nothing was written (no output directory)") from None
            n = sum(not r.get("skipped") for r in done.values())
            raise KeyboardInterrupt(
                f"{n} finished episode(s) kept in {run_dir.episodes}; run the same command again "
                "to resume"
            ) from None
        finally:
            bar.close()
        kept, skipped = _select(done, start, episodes, tasks)
        meta = {
            "n_skipped": len(skipped),
            "seeds": {"start": seeds[0] if tasks is None else None, "skipped": skipped},
            "config": {
                k: v for k, v in vars(settings).items() if k not in ("model", "video_dir", "device")
            }
            | {"model": str(model), "tasks": tasks is not None},
        }
        if run_dir is not None:
            return run_dir.finish(kept, meta)
        return {"metrics": summarize(kept) | meta, "episodes": kept}
    finally:
        if run_dir is not None:
            run_dir.close()


def _next_seeds(
    done: dict[int, dict[str, Any]], start: int, episodes: int, speculate: bool
) -> list[int]:
    """The seeds still to run: those that may be among the first `episodes` kept ones (and,
    with `speculate`, a few more in case some are skipped, for idle workers); [] once the
    first `episodes` kept seeds and every seed before them are done."""
    missing: list[int] = []
    kept, seed = 0, start
    while kept + len(missing) < episodes:
        rec = done.get(seed - start)
        if rec is None:
            missing.append(seed)
        elif not rec.get("skipped"):
            kept += 1
        seed += 1
    if not missing:
        return []
    extra = len(missing) // 20 + 1 if speculate else 0
    more: list[int] = []
    while len(more) < extra:
        if seed - start not in done:
            more.append(seed)
        seed += 1
    return missing + more


def _select(
    done: dict[int, dict[str, Any]],
    start: int,
    episodes: int,
    tasks: Sequence[TaskSpec] | None,
    partial: bool = False,
) -> tuple[list[dict[str, Any]], list[int]]:
    """The kept episodes in order and the skipped seeds before the last of them (the same
    whatever order the records finished in, and after any number of resumes)."""
    kept: list[dict[str, Any]] = []
    skipped: list[int] = []
    if tasks is not None:
        for i in range(len(tasks)):
            rec = done.get(i)
            if rec is None:
                if partial:
                    continue
                raise EvaluationError(f"task {i + 1} has no result")  # pragma: no cover
            (skipped.append(int(rec["seed"])) if rec.get("skipped") else kept.append(rec))
        return kept, skipped
    if partial:
        return [r for r in done.values() if not r.get("skipped")][:episodes], []
    seed = start
    while len(kept) < episodes:
        rec = done[seed - start]
        if rec.get("skipped"):
            skipped.append(seed)
        else:
            kept.append(rec)
        seed += 1
    return kept, skipped


def _check_seed(seed: int, allow_validation: bool) -> None:
    from langpolicy.constants import TEST_SEED_START, VALIDATION_SEED_START

    floor = VALIDATION_SEED_START if allow_validation else TEST_SEED_START
    if seed < floor:
        raise InvalidInputError(
            f"evaluation seeds must be >= {floor} ("
            + (
                "validation or test"
                if allow_validation
                else f"test; --validation admits {VALIDATION_SEED_START}..{TEST_SEED_START - 1}"
            )
            + f"), got {seed}: training data comes from lower seeds"
        )


def _num(value: float | None, fmt: str = ".3f") -> str:
    return "-" if value is None else format(value, fmt)


def print_table(m: dict[str, Any]) -> None:
    """The paper's Table 1 row (Pick Pour Seq Dtc PIn QDif MAE Dst, pour success by feature
    set), then the rates with their 95% CIs."""
    cols = ["Pick", "Pour", "Seq", "Dtc", "PIn", "QDif", "MAE", "Dst"]
    cols += [("None" if f == "none" else f) for f in m["by_features"]]
    values = [
        _num(m["pick"]["rate"], ".2f"),
        _num(m["pour"]["rate"], ".2f"),
        _num(m["seq"]["rate"], ".2f"),
        f"{_num(m['dtc']['pick'], '.2f')}/{_num(m['dtc']['pour'], '.2f')}",
        _num(m["pin"]["mean"], ".2f"),
        _num(m["qdif"]["rate"], ".2f"),
        f"{_num(m['mae']['pick'], '.2f')}/{_num(m['mae']['pour'], '.2f')}",
        f"{_num(m['dst']['pick'], '.1f')}/{_num(m['dst']['pour'], '.1f')}",
    ]
    values += [_num(v["rate"], ".2f") for v in m["by_features"].values()]
    widths = [max(len(c), len(v)) + 1 for c, v in zip(cols, values, strict=True)]
    print("".join(c.rjust(w) for c, w in zip(cols, widths, strict=True)))
    print("".join(v.rjust(w) for v, w in zip(values, widths, strict=True)))
    print("(Dtc, MAE in rad, Dst in cm: pick/pour; feature-set columns: pour success)")
    print(f"\n{'metric':<22}{'rate':>7}  {'95% CI':<15}{'n':>5}")
    for key in ("pick", "pour", "seq", "pour_given_pick", "qdif"):
        r = m[key]
        print(f"{key:<22}{r['rate']:>7.3f}  [{r['ci95'][0]:.2f}, {r['ci95'][1]:.2f}]   {r['n']:>5}")
    for key, label in (("dtc", "dtc"), ("attention_accuracy", "attention acc.")):
        print(f"{label:<22}pick {_num(m[key]['pick'])}  pour {_num(m[key]['pour'])}")
    for key, label in (("mae", "mae (rad)"), ("dst", "dst (cm)")):
        n = m[key]["n"]
        print(
            f"{label:<22}pick {_num(m[key]['pick'])} (n {n['pick']})  "
            f"pour {_num(m[key]['pour'])} (n {n['pour']})"
        )
    print(f"{'pin':<22}{_num(m['pin']['mean'])} (n {m['pin']['n']})")
    by = ", ".join(
        f"{k} {_num(v['rate'], '.2f')} (n {v['n']})" for k, v in m["by_features"].items()
    )
    print(f"{'pour by feature set':<22}{by}")
    print(
        f"skipped seeds {m.get('n_skipped', 0)}, blow-ups {m['n_blowup']}, "
        f"time-outs {m['n_timeout']}"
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

"""Evaluate a policy over many scenes in closed loop, in parallel; write the metrics.

The parts live in their own modules: `settings` (how each episode runs, the arguments that
define the results), `evaluator` (one process's policy and the pool of them), `selection`
(which seeds run and are kept), `run_dir` (the output directory: run.json, the journals,
the lock) and `table` (the printed row)."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from langpolicy.errors import InvalidInputError
from langpolicy.evaluate.evaluator import EpisodeItem, Evaluator, episode_runner
from langpolicy.evaluate.metrics import summarize
from langpolicy.evaluate.run_dir import EvaluationError, RunDir, check_out_dir, write_results
from langpolicy.evaluate.selection import check_seed, next_seeds, select
from langpolicy.evaluate.settings import EvalSettings, run_arguments
from langpolicy.evaluate.table import print_table
from langpolicy.evaluate.tasks import TaskSpec
from langpolicy.parallel import Backend, connect, current_backend
from langpolicy.provenance import provenance

__all__ = [
    "EvalSettings",
    "EvaluationError",
    "check_out_dir",
    "evaluate_seeds",
    "print_table",
    "summarize",
    "write_results",
]


def evaluate_seeds(
    model: str | Path | None,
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
    policy: str | None = None,
    policy_args: Mapping[str, Any] | None = None,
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
    langpolicy.parallel.current_backend()) runs the episodes; the results do not depend on it.

    `policy` ("package.module:factory") scores a policy of the protocol
    (langpolicy.evaluate.protocol), made by calling the factory with `policy_args` in every
    worker, instead of the checkpoint `model`; the metrics are the same.

    (Longer than a screen for its signature alone: each keyword is one of `langpolicy
    evaluate`'s flags.)"""
    if (model is None) == (policy is None):
        raise InvalidInputError("give a checkpoint (--model) or a policy (--policy), not both")
    backend = backend or current_backend()
    out_dir = None if out is None else check_out_dir(out)
    settings = EvalSettings(
        model="" if model is None else str(model),
        perception=perception,
        detector=None if detector is None else str(detector),
        mode=mode,
        heldout_words=heldout_words,
        illumination=illumination,
        push=push,
        expert_filter=expert_filter,
        expert=expert,
        video_dir=None if video_dir is None else str(video_dir),
        grounding=grounding,
        policy=policy,
        policy_args=tuple(sorted((policy_args or {}).items())),
        device=device,
    )
    _check_request(settings, start, episodes, workers, tasks, allow_validation)
    # model and detector loaded and checked here, before any directory or worker
    local = Evaluator(settings)
    if not backend.is_local:
        connect(backend)
    run_dir = None
    if out_dir is not None:
        args = run_arguments(settings, start, episodes, allow_validation, tasks)
        run_dir = RunDir(out_dir, args)
    try:
        run = _Evaluation(settings, start, episodes, tasks, workers, backend, local, run_dir)
        run.run(progress)
        kept, skipped = select(run.done, start, episodes, tasks)
        meta = run.meta(skipped)
        if run_dir is not None:
            return run_dir.finish(kept, meta)
        return {"metrics": summarize(kept) | meta, "episodes": kept}
    finally:
        if run_dir is not None:
            run_dir.close()


def _check_request(
    settings: EvalSettings,
    start: int,
    episodes: int,
    workers: int,
    tasks: Sequence[TaskSpec] | None,
    allow_validation: bool,
) -> None:
    """The errors an evaluation's arguments give before anything is loaded or written."""
    if workers < 1 or episodes < 1:
        raise InvalidInputError(f"workers and episodes must be >= 1, got {workers}, {episodes}")
    for seed in [t.seed for t in tasks] if tasks is not None else [start]:
        check_seed(seed, allow_validation)
    if tasks is not None and not tasks:
        raise InvalidInputError("tasks is empty; give at least one episode")
    if settings.policy is None and not Path(settings.model).is_file():
        raise InvalidInputError(f"no policy at {settings.model}")


@dataclass
class _Evaluation:
    """One evaluation's episodes as they finish: in `done` (index -> record), and appended
    to the run directory's journals when there is one."""

    settings: EvalSettings
    start: int
    episodes: int
    tasks: Sequence[TaskSpec] | None
    workers: int
    backend: Backend
    local: Evaluator
    run_dir: RunDir | None
    done: dict[int, dict[str, Any]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.run_dir is not None:
            self.done = self.run_dir.done  # what an earlier run of these arguments finished

    def run(self, progress: bool) -> None:
        """Every episode still missing; Ctrl-C keeps what finished, saying where."""
        want_total = len(self.tasks) if self.tasks is not None else self.episodes
        kept_before = len(select(self.done, self.start, self.episodes, self.tasks, True)[0])
        bar = tqdm(
            total=want_total,
            initial=min(kept_before, want_total),
            desc="evaluate",
            unit="ep",
            disable=not progress,
        )

        def record(rec: dict[str, Any]) -> None:
            if self.run_dir is not None:
                self.run_dir.append(rec)
            else:
                self.done[int(rec["index"])] = rec
            if rec.get("skipped"):
                bar.set_postfix(skipped=sum(bool(r.get("skipped")) for r in self.done.values()))
            elif bar.n < want_total:
                bar.update(1)

        try:
            self._run_tasks(record) if self.tasks is not None else self._run_seeds(record)
        except KeyboardInterrupt:
            bar.close()
            if self.run_dir is None:
                raise KeyboardInterrupt("nothing was written (no output directory)") from None
            n = sum(not r.get("skipped") for r in self.done.values())
            raise KeyboardInterrupt(
                f"{n} finished episode(s) kept in {self.run_dir.episodes}; run the same "
                "command again to resume"
            ) from None
        finally:
            bar.close()

    def _run_tasks(self, record: Callable[[dict[str, Any]], None]) -> None:
        assert self.tasks is not None
        items = [
            EpisodeItem(i, t, f"{t.seed}-line{i + 1}")
            for i, t in enumerate(self.tasks)
            if i not in self.done
        ]
        if items:
            with episode_runner(self.settings, self.workers, self.local, self.backend) as run:
                for rec in run(items):
                    record(rec)

    def _run_seeds(self, record: Callable[[dict[str, Any]], None]) -> None:
        # in one process, the loop runs what it needs; workers get a few seeds more, in case
        # some are skipped
        speculate = self.settings.expert_filter and (self.workers > 1 or not self.backend.is_local)
        start, episodes = self.start, self.episodes
        batch = next_seeds(self.done, start, episodes, speculate)
        if not batch:
            return
        with episode_runner(self.settings, self.workers, self.local, self.backend) as run:
            while batch:
                items = [EpisodeItem(s - start, TaskSpec(s), str(s)) for s in batch]
                for rec in run(items):
                    record(rec)
                batch = next_seeds(self.done, start, episodes, speculate)

    def meta(self, skipped: list[int]) -> dict[str, Any]:
        """What metrics.json holds besides the metrics: the skipped seeds, the config."""
        s = self.settings
        config = {k: v for k, v in vars(s).items() if k not in ("model", "video_dir", "device")}
        return {
            "n_skipped": len(skipped),
            "seeds": {"start": self.start if self.tasks is None else None, "skipped": skipped},
            "config": config
            | {"model": None if s.policy else s.model, "tasks": self.tasks is not None}
            | {"policy_args": dict(s.policy_args)},
            "provenance": provenance(),
        }

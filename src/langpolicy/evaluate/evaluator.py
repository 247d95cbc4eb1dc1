"""One process's share of an evaluation: the policy, the runner config and the perception,
one episode per call; and the pool that runs the episodes in process, on workers or on Ray."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from langpolicy.evaluate.metrics import joint_mae
from langpolicy.evaluate.settings import EvalSettings
from langpolicy.evaluate.tasks import TaskSpec, resolve
from langpolicy.parallel import Backend, Job, open_pool

if TYPE_CHECKING:
    from langpolicy.evaluate.runner import EpisodeOutcome
    from langpolicy.evaluate.tasks import ResolvedTask
    from langpolicy.expert.rollout import ExpertEpisode


@dataclass(frozen=True)
class EpisodeItem:
    index: int
    spec: TaskSpec
    name: str


class Evaluator:
    """One process's policy, runner config and perception; runs one episode per call."""

    def __init__(self, settings: EvalSettings) -> None:
        from langpolicy.device import policy_on
        from langpolicy.evaluate.perception import make_perception
        from langpolicy.evaluate.runner import RunnerConfig, step_limits
        from langpolicy.policy.checkpoint import extra_info, load_policy
        from langpolicy.sim.variation import Push

        self.settings = settings
        self.policy: Any
        if settings.policy is not None:
            from langpolicy.evaluate.protocol import make_policy

            self.policy = make_policy(settings.policy, dict(settings.policy_args))
            extra = {}  # the default step limits
        else:
            self.policy = policy_on(load_policy(settings.model), settings.device)
            extra = extra_info(settings.model)
        make_perception(settings.perception, np.random.default_rng(0), settings.detector)
        max_pick_steps, max_pour_steps = step_limits(extra)
        self.cfg = RunnerConfig(
            max_pick_steps=max_pick_steps,
            max_pour_steps=max_pour_steps,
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
        """The record of one episode (episodes.jsonl's line), or of a skipped seed."""
        from langpolicy.evaluate.perception import make_perception
        from langpolicy.evaluate.runner import STREAM_EVAL_ORDER, run_episode
        from langpolicy.sim.seeds import stream
        from langpolicy.viz.video import EpisodeFilm

        s = self.settings
        task = resolve(item.spec, s.heldout_words)
        seed = task.scene.seed
        demo = self._demonstration(task)
        if demo is not None and s.expert_filter and not demo.success:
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
        record = outcome.to_json()
        record.update(
            index=item.index,
            perception=perception.name,
            pick_features=task.pick_features,
            pour_features=task.pour_features,
            expert_success=None if demo is None else demo.success,
            mae=_mae(outcome, demo),
        )
        if film is not None and s.video_dir is not None and film.frames:
            path = Path(s.video_dir) / f"{item.name}.mp4"
            film.write(path)
            record["video"] = str(path)
        return record

    def _demonstration(self, task: ResolvedTask) -> ExpertEpisode | None:
        """The expert's demonstration of the task, where the settings need it (the filter,
        the MAE, GT mode)."""
        from langpolicy.expert.rollout import run_expert

        s = self.settings
        if s.expert or s.expert_filter or s.mode == "gt":
            return run_expert(task.scene, record_images=False)
        return None


def _mae(outcome: EpisodeOutcome, demo: ExpertEpisode | None) -> dict[str, float | None]:
    """Per sub-task, the joint MAE between the episode's states and a successful
    demonstration's."""
    mae: dict[str, float | None] = {"pick": None, "pour": None}
    if demo is not None and demo.success:
        mae["pick"] = joint_mae(outcome.pick.states, demo.pick.states)
        if outcome.pour is not None:
            mae["pour"] = joint_mae(outcome.pour.states, demo.pour.states)
    return mae


def _init_process(settings: EvalSettings) -> Evaluator:
    import torch

    torch.set_num_threads(1)
    return Evaluator(settings)


def _run_item(evaluator: Evaluator, item: EpisodeItem) -> dict[str, Any]:
    return evaluator.run(item)


@contextmanager
def episode_runner(
    settings: EvalSettings, workers: int, local: Evaluator, backend: Backend
) -> Iterator[Any]:
    """A function mapping items to records (unordered): in process (`local`, loaded by the
    caller, which checked the model and the detector so), on worker processes, or as Ray
    tasks (langpolicy.parallel)."""
    if workers == 1 and backend.is_local:
        yield lambda items: map(local.run, items)
        return
    job = Job(_init_process, (settings,), _run_item, "evaluation worker")
    with open_pool(backend, workers, job) as pool:
        yield lambda items: (rec for _, rec in pool.map_unordered((i.index, i) for i in items))

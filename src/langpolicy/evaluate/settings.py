"""How every episode of an evaluation runs, and the arguments that define its results."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

from langpolicy.errors import InvalidInputError, unknown
from langpolicy.evaluate.run_dir import sha256
from langpolicy.evaluate.tasks import TaskSpec

MODES: Final[tuple[str, ...]] = ("cl", "gt")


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
    policy: str | None = None
    """A policy of the protocol (langpolicy.evaluate.protocol), "package.module:factory",
    scored instead of the checkpoint `model`."""
    policy_args: tuple[tuple[str, Any], ...] = ()
    """The keyword arguments the `policy` factory is called with."""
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
        from langpolicy.shipped import SHIPPED_DETECTOR

        detector = Path(settings.detector) if settings.detector else SHIPPED_DETECTOR
    task_digest = None
    if tasks is not None:
        rows = json.dumps([vars(t) for t in tasks], sort_keys=True).encode()
        task_digest = hashlib.sha256(rows).hexdigest()
    own = settings.policy is not None  # a protocol policy: no checkpoint file
    return {
        "model": None if own else str(Path(settings.model).resolve()),
        "model_sha256": None if own else sha256(settings.model),
        "perception": settings.perception,
        "detector": None if detector is None else str(detector.resolve()),
        "detector_sha256": sha256(detector) if detector and detector.is_file() else None,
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
        "policy": settings.policy,
        "policy_args": dict(settings.policy_args) if own else None,
    }


def _grounder_sha256() -> str:
    from langpolicy.shipped import SHIPPED_GROUNDER

    return sha256(SHIPPED_GROUNDER)

"""Closed-loop episodes: perception -> policy -> env at 20 Hz, pick then pour, no resets."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any, Final, Protocol

import numpy as np

from langpolicy.data.candidates import CandidateSlots
from langpolicy.data.record import STREAM_LANGUAGE
from langpolicy.errors import InvalidInputError
from langpolicy.lang.describe import describe_pick, describe_pour
from langpolicy.policy.model import ActOutput, LanguagePolicy
from langpolicy.sim.env import ACTION_HIGH, ACTION_LOW, EnvConfig, TabletopEnv
from langpolicy.sim.scene import Scene
from langpolicy.sim.seeds import stream

PHI_DONE: Final[float] = 0.95
"""A sub-task ends when the policy's phase reaches this (or at the step limit)."""
PICK_JUDGE_STEPS: Final[int] = 20
"""Pick success is judged over the 1 s after the pick sub-task ends (the last target held)."""
POUR_SETTLE_STEPS: Final[int] = 10
"""After the pour, particles in flight get 0.5 s to land before they are counted."""
STREAM_EVAL_ORDER: Final[int] = 7


Observer = Callable[[str, TabletopEnv, ActOutput, CandidateSlots], None]
"""Called after every control step with the sub-task name, the env, the policy's output
and the candidates (for videos and plots)."""


class Perception(Protocol):
    name: str

    def candidates(self, env: TabletopEnv, image: np.ndarray, target_id: str) -> CandidateSlots: ...


@dataclass(frozen=True)
class RunnerConfig:
    """Step limits come from the policy's training data (1.5x its longest demonstration)."""

    max_pick_steps: int = 250
    max_pour_steps: int = 320
    phi_done: float = PHI_DONE

    def __post_init__(self) -> None:
        if self.max_pick_steps < 1 or self.max_pour_steps < 1:
            raise InvalidInputError(
                f"step limits must be >= 1, got {self.max_pick_steps}, {self.max_pour_steps}"
            )


@dataclass
class SubtaskOutcome:
    text: str
    candidate_ids: tuple[str, ...]
    attention: dict[str, float]
    attended: str
    steps: int
    timed_out: bool
    states: list[list[float]] = field(default_factory=list)


@dataclass
class EpisodeOutcome:
    """One closed-loop episode, as written to episodes.jsonl."""

    seed: int
    cup: str
    bowl: str
    quantity: str
    pick: SubtaskOutcome
    pour: SubtaskOutcome | None
    pick_success: bool
    pour_success: bool
    particles: dict[str, Any]
    status: str

    @property
    def seq_success(self) -> bool:
        return self.pick_success and self.pour_success

    def to_json(self, with_states: bool = False) -> dict[str, Any]:
        d = asdict(self)
        for key in ("pick", "pour"):
            if d[key] is not None and not with_states:
                d[key].pop("states")
        return d


def generated_texts(scene: Scene, heldout: bool = False) -> tuple[str, str]:
    """The pick and pour sentences the generator gives this scene (the data's stream)."""
    classes = [o.cls for o in scene.objects]
    rng = stream(scene.seed, STREAM_LANGUAGE)
    pick = describe_pick(classes, scene.task.cup, rng, heldout).text
    pour = describe_pour(classes, scene.task.bowl, scene.task.quantity, rng, heldout).text
    return pick, pour


def _subtask(
    env: TabletopEnv,
    policy: LanguagePolicy,
    perception: Perception,
    state: np.ndarray,
    text: str,
    target: str,
    limit: int,
    cfg: RunnerConfig,
    name: str,
    observer: Observer | None,
) -> tuple[np.ndarray, SubtaskOutcome, bool]:
    image = env.render()
    slots = perception.candidates(env, image, target)
    attn = policy.reset(slots.features, slots.mask, text, state)
    ids = tuple(i for i, m in zip(slots.ids, slots.mask, strict=True) if m)
    attention = {i: float(a) for i, a, m in zip(slots.ids, attn, slots.mask, strict=True) if m}
    attended = max(attention, key=lambda k: attention[k]) if attention else ""
    states = [state.tolist()]
    steps, done = 0, False
    while steps < limit:
        out = policy.act(state)
        action = np.clip(out.target, ACTION_LOW, ACTION_HIGH)
        state, _, terminated, _, _ = env.step(action)
        steps += 1
        states.append(state.tolist())
        if observer is not None:
            observer(name, env, out, slots)
        if terminated:
            return state, SubtaskOutcome(text, ids, attention, attended, steps, False, states), True
        if out.phi >= cfg.phi_done:
            done = True
            break
    outcome = SubtaskOutcome(text, ids, attention, attended, steps, not done, states)
    return state, outcome, False


def _hold(
    env: TabletopEnv, state: np.ndarray, steps: int
) -> tuple[np.ndarray, dict[str, Any], bool]:
    """Hold the current state as the target for `steps`; returns (state, info, blown up)."""
    target = np.clip(state, ACTION_LOW, ACTION_HIGH)
    info: dict[str, Any] = {}
    for _ in range(steps):
        state, _, terminated, _, info = env.step(target)
        if terminated:
            return state, info, True
    return state, info, False


def run_episode(
    policy: LanguagePolicy,
    scene: Scene,
    perception: Perception,
    *,
    pick_text: str | None = None,
    pour_text: str | None = None,
    cfg: RunnerConfig | None = None,
    env: TabletopEnv | None = None,
    heldout_words: bool = False,
    observer: Observer | None = None,
) -> EpisodeOutcome:
    """The sequential task: pick sentence, then pour sentence from wherever the pick left
    the robot and the cup. Never ends on a simulator success signal."""
    cfg = cfg or RunnerConfig()
    env = env or TabletopEnv(
        EnvConfig(max_steps=cfg.max_pick_steps + cfg.max_pour_steps + 100), render_mode=None
    )
    gen_pick, gen_pour = generated_texts(scene, heldout_words)
    pick_text = pick_text or gen_pick
    pour_text = pour_text or gen_pour
    task = scene.task
    state, info = env.reset(options={"scene": scene})
    state, pick, blown = _subtask(
        env,
        policy,
        perception,
        state,
        pick_text,
        task.cup,
        cfg.max_pick_steps,
        cfg,
        "pick",
        observer,
    )
    if blown:
        return EpisodeOutcome(
            scene.seed, task.cup, task.bowl, task.quantity, pick, None, False, False, {}, "blowup"
        )
    state, info, blown = _hold(env, state, PICK_JUDGE_STEPS)  # judged over the next second
    if blown:
        return EpisodeOutcome(
            scene.seed, task.cup, task.bowl, task.quantity, pick, None, False, False, {}, "blowup"
        )
    pick_success = bool(info["pick_success"])
    state, pour, blown = _subtask(
        env,
        policy,
        perception,
        state,
        pour_text,
        task.bowl,
        cfg.max_pour_steps,
        cfg,
        "pour",
        observer,
    )
    if not blown:
        state, info, blown = _hold(env, state, POUR_SETTLE_STEPS)
    status = "blowup" if blown else ("timeout" if pick.timed_out or pour.timed_out else "ok")
    particles = info.get("particles", {}) if not blown else {}
    pour_success = bool(info.get("pour_success", False)) and not blown
    return EpisodeOutcome(
        scene.seed,
        task.cup,
        task.bowl,
        task.quantity,
        pick,
        pour,
        pick_success,
        pour_success,
        particles,
        status,
    )

"""Closed-loop episodes: perception -> policy -> env at 20 Hz, pick then pour, no resets."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Final, Literal, Protocol

import numpy as np

from langpolicy.constants import (
    MAX_PICK_STEPS,
    MAX_POUR_STEPS,
    N_DOF,
    PICK_JUDGE_STEPS,
    POUR_SETTLE_STEPS,
)
from langpolicy.data.candidates import CandidateSlots
from langpolicy.data.record import STREAM_LANGUAGE
from langpolicy.errors import InvalidInputError, unknown
from langpolicy.evaluate.events import EpisodeProbe
from langpolicy.evaluate.outcome import EpisodeOutcome as EpisodeOutcome
from langpolicy.evaluate.outcome import SubtaskOutcome as SubtaskOutcome
from langpolicy.evaluate.protocol import Action, ModulePolicy, Policy, as_action, observation
from langpolicy.lang.describe import Description, describe_pick, describe_pour
from langpolicy.policy.base import ActOutput, PolicyModule, uniform_attention
from langpolicy.sim.env import ACTION_HIGH, ACTION_LOW, EnvConfig, TabletopEnv
from langpolicy.sim.scene import Scene
from langpolicy.sim.seeds import stream
from langpolicy.sim.variation import Push

if TYPE_CHECKING:
    from langpolicy.grounding.parser import Grounder
    from langpolicy.grounding.resolve import Grounding

PHI_DONE: Final[float] = 0.95
"""A sub-task ends when the policy's phase reaches this (or at the step limit)."""
STREAM_EVAL_ORDER: Final[int] = 7
GROUNDING_MODES: Final[tuple[str, ...]] = ("instruction", "check", "off")
"""How an episode uses the grounder (RunnerConfig.grounding)."""
JUDGES: Final[tuple[str, ...]] = ("sentence", "scene")


Observer = Callable[[str, TabletopEnv, ActOutput, CandidateSlots], None]
"""Called after every control step with the sub-task name, the env, the policy's output
and the candidates (for videos and plots)."""


class Perception(Protocol):
    name: str

    def candidates(
        self, env: TabletopEnv, image: np.ndarray | None = None, target_id: str = ""
    ) -> CandidateSlots: ...


@dataclass(frozen=True)
class RunnerConfig:
    """Step limits come from the policy's training data (1.5x its longest demonstration);
    `lighting` and `push` are the generalization tests' variations."""

    max_pick_steps: int = MAX_PICK_STEPS
    max_pour_steps: int = MAX_POUR_STEPS
    phi_done: float = PHI_DONE
    lighting: str | None = None
    """EnvConfig.lighting: None (the training lights) or "heldout" (the illumination test)."""
    push: Push | None = None
    """Push the arm once during the pick, at 30% of the tool's way to the cup (Fig. 4)."""
    grounding: Literal["instruction", "check", "off"] = "instruction"
    """"instruction": each sentence is grounded against the first camera image before the
    robot moves; an episode whose sentence fits no object or several is refused (a failure,
    no physics stepped), and the policy reads the grounded target's description in its
    training words (`Grounding.instruction`). "check": the same refusal, but the policy reads
    the user's own words. "off": no grounding (the paper's protocol)."""

    def __post_init__(self) -> None:
        if self.max_pick_steps < 1 or self.max_pour_steps < 1:
            raise InvalidInputError(
                f"step limits must be >= 1, got {self.max_pick_steps}, {self.max_pour_steps}"
            )
        if self.grounding not in GROUNDING_MODES:
            raise unknown("grounding mode", self.grounding, GROUNDING_MODES)


def generated_descriptions(scene: Scene, heldout: bool = False) -> tuple[Description, Description]:
    """The pick and pour descriptions the generator gives this scene (the data's stream)."""
    classes = [o.cls for o in scene.objects]
    rng = stream(scene.seed, STREAM_LANGUAGE)
    pick = describe_pick(classes, scene.task.cup, rng, heldout)
    pour = describe_pour(classes, scene.task.bowl, scene.task.quantity, rng, heldout)
    return pick, pour


def generated_texts(scene: Scene, heldout: bool = False) -> tuple[str, str]:
    """The pick and pour sentences the generator gives this scene (the data's stream)."""
    pick, pour = generated_descriptions(scene, heldout)
    return pick.text, pour.text


def step_limits(extra: Mapping[str, Any]) -> tuple[int, int]:
    """The (pick, pour) step limits a checkpoint's extra info records (1.5x its training
    data's longest demonstrations), the defaults where it records none."""
    pick = int(extra.get("max_pick_steps", MAX_PICK_STEPS))
    pour = int(extra.get("max_pour_steps", MAX_POUR_STEPS))
    return pick, pour


@dataclass(frozen=True)
class SubtaskSpec:
    """One sub-task of an episode: what the policy is told and for how long."""

    name: str
    """"pick" or "pour"."""
    text: str
    """The sentence the policy reads."""
    target: str
    """The object perception is asked about (the seed's or the sentence's target)."""
    limit: int
    """The step limit: a sub-task not done by then has timed out."""
    feed: np.ndarray | None = None
    """(T, 7): the states the policy is given instead of the simulated ones (GT mode), the
    last one after T steps."""


@dataclass
class _Episode:
    """What the sub-tasks of one episode share, and how it ends."""

    env: TabletopEnv
    policy: Policy
    perception: Perception
    probe: EpisodeProbe
    observer: Observer | None
    scene: Scene
    mode: str
    groundings: Mapping[str, Grounding]

    def ended(
        self,
        pick: SubtaskOutcome,
        pour: SubtaskOutcome | None,
        pick_ok: bool,
        pour_ok: bool,
        particles: dict[str, Any],
        status: str,
    ) -> EpisodeOutcome:
        task = self.scene.task
        return EpisodeOutcome(
            self.scene.seed, task.cup, task.bowl, task.quantity, pick, pour, pick_ok, pour_ok,
            particles, status, self.mode, self.probe.to_json(),
            {k: g.to_json() for k, g in self.groundings.items()},
        )  # fmt: skip


def _subtask(
    ep: _Episode, spec: SubtaskSpec, state: np.ndarray, info: dict[str, Any]
) -> tuple[np.ndarray, SubtaskOutcome, bool, dict[str, Any]]:
    """One sub-task until the policy says done (or the step limit); returns (state, outcome,
    blown up, info)."""
    env, policy, perception, observer, probe = (
        ep.env, ep.policy, ep.perception, ep.observer, ep.probe
    )  # fmt: skip
    name, text, target, limit, feed = spec.name, spec.text, spec.target, spec.limit, spec.feed
    image = env.render()
    slots = perception.candidates(env, image, target)
    given = state if feed is None else feed[0]
    policy.reset(text, observation(given, name, text, slots, image))
    ids = tuple(i for i, m in zip(slots.ids, slots.mask, strict=True) if m)
    attention = dict(getattr(policy, "attention", None) or {})
    # a variant without attention (uniform) attends to nothing: no attention accuracy
    attended = (
        max(attention, key=lambda k: attention[k])
        if attention and getattr(policy, "has_attention", True)
        else ""
    )
    states = [state.tolist()]
    probe.start(name, env, info)
    steps, done, blown = 0, False, False
    while steps < limit:
        act = as_action(policy.act(observation(given, name, text, slots)))
        action = np.clip(act.target, ACTION_LOW, ACTION_HIGH)
        state, _, blown, _, info = env.step(action)
        steps += 1
        states.append(state.tolist())
        if blown:
            break
        probe.step(name, env, action, info, steps)
        if observer is not None:
            observer(name, env, _act_output(policy, act, slots), slots)
        given = state if feed is None else feed[min(steps, len(feed) - 1)]
        if act.done:
            done = True
            break
    timed_out = not done and not blown
    outcome = SubtaskOutcome(
        text, ids, attention, attended, steps, timed_out, states, probe.tools[name]
    )
    return state, outcome, blown, info


def _act_output(policy: Policy, act: Action, slots: CandidateSlots) -> ActOutput:
    """What an observer draws: the module's own output, or one made of a plain Action."""
    if isinstance(policy, ModulePolicy) and policy.last_output is not None:
        return policy.last_output
    return ActOutput(
        act.target, uniform_attention(slots.mask), 1.0 if act.done else 0.0, act.target[None]
    )


def _hold(
    env: TabletopEnv,
    state: np.ndarray,
    steps: int,
    probe: EpisodeProbe | None = None,
    name: str = "",
) -> tuple[np.ndarray, dict[str, Any], bool]:
    """Hold the current state as the target for `steps`; returns (state, info, blown up)."""
    target = np.clip(state, ACTION_LOW, ACTION_HIGH)
    info: dict[str, Any] = {}
    for k in range(steps):
        state, _, terminated, _, info = env.step(target)
        if terminated:
            return state, info, True
        if probe is not None:
            probe.step(name, env, target, info, k + 1, settling=True)
    return state, info, False


def _ground(
    env: TabletopEnv,
    scene: Scene,
    perception: Perception,
    texts: Mapping[str, str],
    grounder: Grounder | None,
) -> dict[str, Grounding]:
    """Each sentence grounded against the scene's first camera image."""
    from langpolicy.evaluate.sentences import ground_episode

    env.reset(options={"scene": scene})
    return ground_episode(env, perception, texts, grounder)


def _judged_task(scene: Scene, groundings: Mapping[str, Grounding]) -> Scene:
    """The scene with the task its sentences name: each grounded target that is a scene
    object replaces the seed's, and the pour's quantity the seed's."""
    pick, pour = groundings.get("pick"), groundings.get("pour")
    cup = pick.target if pick is not None and pick.target in scene.ids else None
    bowl = pour.target if pour is not None and pour.target in scene.ids else None
    quantity = pour.quantity if pour is not None and pour.ok else None
    return scene.with_task(cup, bowl, quantity)


def _refused(
    scene: Scene, texts: Mapping[str, str], groundings: Mapping[str, Grounding], mode: str
) -> EpisodeOutcome:
    """The outcome of an episode whose sentences were not grounded: nothing moved."""
    pick = SubtaskOutcome(texts["pick"], (), {}, "", 0, False, [], [])
    pour = SubtaskOutcome(texts["pour"], (), {}, "", 0, False, [], []) if texts["pour"] else None
    task = scene.task
    return EpisodeOutcome(
        scene.seed, task.cup, task.bowl, task.quantity, pick, pour, False, False, {},
        "refused", mode, {"grasp": None, "pour_event": None, "push": None},
        {k: g.to_json() for k, g in groundings.items()},
    )  # fmt: skip


def run_episode(
    policy: PolicyModule | Policy,
    scene: Scene,
    perception: Perception,
    *,
    pick_text: str | None = None,
    pour_text: str | None = None,
    cfg: RunnerConfig | None = None,
    env: TabletopEnv | None = None,
    heldout_words: bool = False,
    observer: Observer | None = None,
    gt_states: Mapping[str, np.ndarray] | None = None,
    grounder: Grounder | None = None,
    force: bool = False,
    judge: Literal["sentence", "scene"] | None = None,
) -> EpisodeOutcome:
    """The sequential task: pick sentence, then pour sentence from wherever the pick left
    the robot and the cup. Never ends on a simulator success signal. `policy` is a
    PolicyModule or any policy of the protocol (langpolicy.evaluate.protocol).

    Sentences not given are the generator's for the seed's own task. Each sentence is first
    grounded (`cfg.grounding`, `ground_episode`); one that fits no object or several ends
    the episode as "refused" before any physics step, unless `force`. `judge` "sentence"
    (the default when a sentence is given) judges success against the objects and the
    quantity the sentences name; "scene" against the scene's task (evaluation, where the
    task is known). `gt_states` ({"pick": (T, 7), "pour": (T', 7)}, a demonstration's
    recorded states) runs GT mode: the policy is given those states instead of the
    simulated ones, and its targets are still executed in the simulator.

    (Over a screen for its keywords and this text; the work is in `_ground` and `_play`.)
    """
    cfg = cfg or RunnerConfig()
    if isinstance(policy, PolicyModule):
        policy = ModulePolicy(policy, cfg.phi_done)
    if judge is None:
        judge = "sentence" if (pick_text or pour_text) else "scene"
    if judge not in JUDGES:
        raise unknown("judge", judge, JUDGES)
    env = env or TabletopEnv(
        EnvConfig(max_steps=cfg.max_pick_steps + cfg.max_pour_steps + 100, lighting=cfg.lighting),
        render_mode=None,
    )
    feeds = _feeds(gt_states)
    if not pick_text or not pour_text:
        gen_pick, gen_pour = generated_texts(scene, heldout_words)
        pick_text = pick_text or gen_pick
        pour_text = pour_text or gen_pour
    texts = {"pick": pick_text, "pour": pour_text}
    mode = "cl" if feeds is None else "gt"
    groundings: dict[str, Grounding] = {}
    reads = dict(texts)
    if cfg.grounding != "off":
        groundings = _ground(env, scene, perception, texts, grounder)
        if not all(g.ok for g in groundings.values()) and not force:
            return _refused(scene, texts, groundings, mode)
        if judge == "sentence":
            scene = _judged_task(scene, groundings)
        if cfg.grounding == "instruction":
            reads = {k: g.instruction or texts[k] for k, g in groundings.items()}
    probe = EpisodeProbe(scene.task.cup, scene.task.bowl, cfg.push)
    ep = _Episode(env, policy, perception, probe, observer, scene, mode, groundings)
    return _play(ep, cfg, texts, reads, feeds)


def _play(
    ep: _Episode,
    cfg: RunnerConfig,
    texts: Mapping[str, str],
    reads: Mapping[str, str],
    feeds: Mapping[str, np.ndarray] | None,
) -> EpisodeOutcome:
    """The pick, the second it is judged over, the pour and the settling; `reads` are the
    sentences the policy reads, `texts` the ones recorded."""
    env, task = ep.env, ep.scene.task
    state, info = env.reset(options={"scene": ep.scene})
    spec = SubtaskSpec("pick", reads["pick"], task.cup, cfg.max_pick_steps, _feed(feeds, "pick"))
    state, pick, blown, info = _subtask(ep, spec, state, info)
    pick.text = texts["pick"]
    if blown:
        return ep.ended(pick, None, False, False, {}, "blowup")
    state, info, blown = _hold(env, state, PICK_JUDGE_STEPS)  # judged over the next second
    if blown:
        return ep.ended(pick, None, False, False, {}, "blowup")
    # a time-out is a failure whatever the physics says (the rule): the policy did not
    # finish the sub-task it was given
    pick_success = bool(info["pick_success"]) and not pick.timed_out
    spec = SubtaskSpec("pour", reads["pour"], task.bowl, cfg.max_pour_steps, _feed(feeds, "pour"))
    state, pour, blown, info = _subtask(ep, spec, state, info)
    pour.text = texts["pour"]
    if not blown:
        state, info, blown = _hold(env, state, POUR_SETTLE_STEPS, ep.probe, "pour")
    status = "blowup" if blown else ("timeout" if pick.timed_out or pour.timed_out else "ok")
    particles = info.get("particles", {}) if not blown else {}
    pour_success = bool(info.get("pour_success", False)) and not blown and not pour.timed_out
    return ep.ended(pick, pour, pick_success, pour_success, particles, status)


def _feed(feeds: Mapping[str, np.ndarray] | None, name: str) -> np.ndarray | None:
    return None if feeds is None else feeds[name]


def _feeds(gt_states: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray] | None:
    if gt_states is None:
        return None
    feeds = {}
    for name in ("pick", "pour"):
        if name not in gt_states:
            raise InvalidInputError(f"gt_states needs a {name!r} entry, got {sorted(gt_states)}")
        a = np.asarray(gt_states[name], dtype=np.float64)
        if a.ndim != 2 or a.shape[0] < 1 or a.shape[1] != N_DOF:
            raise InvalidInputError(
                f"gt_states[{name!r}] must have shape (T >= 1, {N_DOF}), got {a.shape}"
            )
        feeds[name] = a
    return feeds

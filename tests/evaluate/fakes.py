"""Stand-ins for the runner's collaborators, so its rules are tested without physics, a
renderer or the sentence encoder: an env whose state is the last target and whose success
flags come at chosen env steps, a perception that lists the scene's objects, a grounder that
reads sentences from a table, and a policy that says done at a chosen step."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from langpolicy.data.candidates import CandidateSlots, class_value_of
from langpolicy.evaluate.protocol import Action, Observation
from langpolicy.grounding.parser import SlotBelief
from langpolicy.lang.slots import SLOT_VALUES, SLOTS
from langpolicy.sim.objects import object_class
from langpolicy.sim.scene import Scene


class FakeWorld:
    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self.tool_position = np.zeros(3)

    def object_position(self, object_id: str) -> np.ndarray:
        return np.array([0.1 * self.scene.ids.index(object_id), 0.0, 0.0])


@dataclass
class FakeEnv:
    """The state after a step is the target sent. `pick_from` / `pour_from`: the env step
    (counted from the last reset, 1-based) from which info says the pick / pour succeeded
    (None: never); `blow_at`: the step that reports a blow-up."""

    pick_from: int | None = None
    pour_from: int | None = None
    blow_at: int | None = None
    particles: dict[str, Any] = field(
        default_factory=lambda: {"total": 24, "in_cup": 4, "left_cup": 20, "in_bowl": {}}
    )
    offset: float = 0.0
    """Added to every target to give the next state (a state outside the limits, say)."""
    left_from: int | None = None
    """The env step from which one more particle has left the cup (a pour event)."""
    steps: int = 0
    resets: int = 0
    renders: int = 0
    actions: list[np.ndarray] = field(default_factory=list)
    world: FakeWorld | None = None

    def reset(self, options: Mapping[str, Any]) -> tuple[np.ndarray, dict[str, Any]]:
        self.world = FakeWorld(options["scene"])
        self.steps, self.resets = 0, self.resets + 1
        self.actions = []
        return np.full(7, 0.25), {}

    def push(self, push: Any) -> np.ndarray:
        return np.array([1.0, 2.0, 0.0])

    def render(self) -> np.ndarray:
        self.renders += 1
        return np.zeros((320, 569, 3), dtype=np.uint8)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self.steps += 1
        self.actions.append(np.array(action))
        assert self.world is not None
        self.world.tool_position = np.array(action[:3], dtype=np.float64)
        particles = dict(self.particles)
        if self.left_from is not None and self.steps >= self.left_from:
            particles["left_cup"] += 1
        info = {
            "pick_success": self.pick_from is not None and self.steps >= self.pick_from,
            "pour_success": self.pour_from is not None and self.steps >= self.pour_from,
            "particles": particles,
        }
        state = np.array(action, dtype=np.float64) + self.offset
        return state, 0.0, self.steps == self.blow_at, False, info


class FakePerception:
    """Every scene object in the image, in scene order, its box at x 0.1 k, then the
    `extra` detections (e.g. "unmatched:cup-green", a detection of no scene object)."""

    name = "fake"

    def __init__(self, extra: tuple[str, ...] = ()) -> None:
        self.extra = extra
        self.targets: list[str] = []
        self.images: list[tuple[int, ...] | None] = []

    def candidates(
        self, env: Any, image: np.ndarray | None = None, target_id: str = ""
    ) -> CandidateSlots:
        self.targets.append(target_id)
        self.images.append(None if image is None else image.shape)
        ids = list(env.world.scene.ids) + list(self.extra)
        features = np.zeros((6, 5), dtype=np.float32)
        for k, oid in enumerate(ids):
            cls = object_class(oid.removeprefix("unmatched:"))
            features[k] = [class_value_of(cls.index), 0.1 * k, 0.4, 0.1 * k + 0.1, 0.5]
        mask = np.array([k < len(ids) for k in range(6)])
        padded = tuple(ids) + ("",) * (6 - len(ids))
        label = ids.index(target_id) if target_id in ids else -1
        return CandidateSlots(features, mask, label, padded)


def belief(text: str, **slots: str) -> SlotBelief:
    """A certain reading: each slot named has its value, every other slot "none"."""
    probs = {k: {v: float(v == slots.get(k, "none")) for v in SLOT_VALUES[k]} for k in SLOTS}
    return SlotBelief(text, probs, {k: "" for k in SLOTS})


class FakeGrounder:
    """Reads each sentence from its table of beliefs."""

    def __init__(self, table: Mapping[str, SlotBelief]) -> None:
        self.table = dict(table)

    def parse_batch(self, texts: Sequence[str]) -> list[SlotBelief]:
        return [self.table[t] for t in texts]


class FakePolicy:
    """Says done on its `done_at`-th act of each sub-task (None: never); targets `target`
    (default: the state it was given plus 0.01). Records what it was told."""

    def __init__(self, done_at: Mapping[str, int | None], target: np.ndarray | None = None) -> None:
        self.done_at = dict(done_at)
        self.target = target
        self.resets: list[tuple[str, Observation]] = []
        self.acts: list[Observation] = []
        self.k = 0
        self.attention: dict[str, float] = {}
        self.has_attention = True

    def reset(self, instruction: str, observation: Observation) -> None:
        assert observation["instruction"] == instruction
        self.resets.append((instruction, observation))
        self.k = 0
        ids = [i for i, m in zip(observation["candidate_ids"], observation["candidate_mask"],
                                 strict=True) if m]  # fmt: skip
        self.attention = {i: (0.7 if n == 1 else 0.3 / (len(ids) - 1)) for n, i in enumerate(ids)}

    def act(self, observation: Observation) -> Action:
        self.acts.append(observation)
        self.k += 1
        name = ("pick", "pour")[observation["subtask"]]
        state = observation["state"]
        target = self.target if self.target is not None else state + 0.01
        return Action(
            np.array(target), self.done_at[name] is not None and self.k >= self.done_at[name]
        )

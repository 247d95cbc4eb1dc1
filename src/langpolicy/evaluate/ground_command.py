"""`langpolicy ground`: resolve sentences against scenes without moving the robot."""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from langpolicy.errors import InvalidInputError, unknown
from langpolicy.evaluate.perception import make_perception
from langpolicy.evaluate.runner import STREAM_EVAL_ORDER
from langpolicy.grounding.compound import split_task
from langpolicy.grounding.parser import Grounder, load_grounder
from langpolicy.grounding.resolve import Grounding, ground, seen_from_slots
from langpolicy.lang.slots import SUBTASKS
from langpolicy.lang.tokenize import check_sentence
from langpolicy.policy.base import PolicyModule
from langpolicy.sim.env import TabletopEnv
from langpolicy.sim.scene import sample_scene
from langpolicy.sim.seeds import stream, validate_seed


@dataclass(frozen=True)
class GroundQuery:
    """One sentence to ground: the seed's scene, the sub-task, the words."""

    seed: int
    subtask: str
    text: str

    def __post_init__(self) -> None:
        validate_seed(self.seed)
        if self.subtask not in SUBTASKS:
            raise unknown("sub-task", self.subtask, SUBTASKS)
        check_sentence(self.text)


class GroundService:
    """Grounds queries one after the other with one env, perception, grounder and policy
    (the policy gives the attention of the JSON; None leaves it empty)."""

    def __init__(
        self,
        perception: str = "detector",
        detector: str | Path | None = None,
        policy: PolicyModule | None = None,
        grounder: Grounder | None = None,
    ) -> None:
        self.perception_name = perception
        self.detector = detector
        make_perception(perception, np.random.default_rng(0), detector)  # fail early
        self.policy = policy
        self.grounder = grounder or load_grounder()
        self.env = TabletopEnv(render_mode=None)

    def ground(self, query: GroundQuery) -> tuple[Grounding, dict[str, float]]:
        """The grounding of `query` against the scene's first camera image, and the
        policy's attention (candidate id -> probability) for the sentence it would read."""
        scene = sample_scene(query.seed)
        state, _ = self.env.reset(options={"scene": scene})
        perception = make_perception(
            self.perception_name, stream(query.seed, STREAM_EVAL_ORDER), self.detector
        )
        slots = perception.candidates(self.env, self.env.render(), "")
        seen = seen_from_slots(slots.ids, slots.features, slots.mask)
        grounding = ground(self.grounder.parse(self.clause(query)), query.subtask, seen)
        attention: dict[str, float] = {}
        if self.policy is not None and slots.mask.any():
            text = grounding.instruction or query.text
            attn = self.policy.reset(slots.features, slots.mask, text, state)
            attention = {
                i: float(a) for i, a, m in zip(slots.ids, attn, slots.mask, strict=True) if m
            }
        return grounding, attention

    def clause(self, query: GroundQuery) -> str:
        """The words for the query's sub-task: a sentence that says the whole task ("pick
        up the red cup and pour it into the yellow bowl") gives its pick or its pour clause,
        as `run` reads it (`grounding.compound.split_task`); any other sentence is itself."""
        split = split_task(query.text, self.grounder)
        if split is None:
            return query.text
        return split.pick if query.subtask == "pick" else split.pour

    def ground_json(self, query: GroundQuery) -> dict[str, Any]:
        grounding, attention = self.ground(query)
        return {"seed": query.seed, **grounding.to_json(attention)}


def read_queries(path: str | Path) -> Iterator[GroundQuery]:
    """The lines of a `ground --tasks` file: {"seed", "subtask", "text"} (other keys are
    ignored); an error names the file and the line."""
    p = Path(path)
    if not p.is_file():
        raise InvalidInputError(f"tasks file not found: {p}")
    try:
        lines = p.read_text(encoding="utf-8").splitlines()
    except UnicodeDecodeError as err:
        raise InvalidInputError(f"{p}: not UTF-8 text ({err.reason} at byte {err.start})") from None
    for lineno, line in enumerate(lines, 1):
        if not line.strip():
            continue
        where = f"{p}:{lineno}"
        try:
            obj = json.loads(line)
        except json.JSONDecodeError as err:
            raise InvalidInputError(f"{where}: not JSON ({err.msg})") from None
        if not isinstance(obj, dict):
            raise InvalidInputError(f"{where}: a line must be a JSON object, got {obj!r}")
        missing = [k for k in ("seed", "subtask", "text") if k not in obj]
        if missing:
            raise InvalidInputError(f"{where}: missing field {missing[0]!r}")
        seed = obj["seed"]
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise InvalidInputError(f"{where}: field 'seed' must be an integer, got {seed!r}")
        try:
            yield GroundQuery(seed, obj["subtask"], obj["text"])
        except InvalidInputError as err:
            raise InvalidInputError(f"{where}: {err}") from None

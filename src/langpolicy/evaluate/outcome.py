"""What a closed-loop episode did, per sub-task and as a whole, as episodes.jsonl records it."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any


@dataclass
class SubtaskOutcome:
    text: str
    candidate_ids: tuple[str, ...]
    attention: dict[str, float]
    attended: str
    steps: int
    timed_out: bool
    states: list[list[float]] = field(default_factory=list)
    """The simulated states, from the sub-task's start: (steps + 1, 7)."""
    tools: list[list[float]] = field(default_factory=list)
    """The tool point after each step: (steps, 3)."""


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
    mode: str = "cl"
    events: dict[str, Any] = field(default_factory=dict)
    """grasp, pour_event (Event.to_json or None) and push (None or its step and wrench)."""
    grounding: dict[str, Any] = field(default_factory=dict)
    """{"pick": Grounding.to_json(), "pour": ...}; empty when grounding was off."""

    @property
    def seq_success(self) -> bool:
        return self.pick_success and self.pour_success

    def to_json(self, with_states: bool = False) -> dict[str, Any]:
        """The nested record plus the flat keys of episodes.jsonl."""
        d = asdict(self)
        for key in ("pick", "pour"):
            if d[key] is not None and not with_states:
                d[key].pop("states")
                d[key].pop("tools")
        events = d.pop("events")
        grounding = d.get("grounding") or {}
        p = self.particles
        total = int(p.get("total", 0))
        in_bowls = sum(p.get("in_bowl", {}).values())
        in_target = p.get("in_target")
        flat = {
            "pick_text": self.pick.text,
            "pour_text": self.pour.text if self.pour else None,
            "pick_attended": self.pick.attended,
            "pour_attended": self.pour.attended if self.pour else None,
            "pick_attention": dict(self.pick.attention),
            "pour_attention": dict(self.pour.attention) if self.pour else {},
            # the dataset's particle columns; None where the physics blew up
            "particles_total": total if p else None,
            "particles_in_cup": p.get("in_cup"),
            "particles_in_target": in_target,
            "particles_in_other_bowls": in_bowls - in_target if in_target is not None else None,
            "particles_elsewhere": p.get("elsewhere"),
            "poured_fraction": float(p.get("left_cup", 0)) / total if total else None,
            "grasp": events.get("grasp"),
            "pour_event": events.get("pour_event"),
            "push": events.get("push"),
            "pick_grounding": (grounding.get("pick") or {}).get("status"),
            "pour_grounding": (grounding.get("pour") or {}).get("status"),
        }
        return {**d, **flat}

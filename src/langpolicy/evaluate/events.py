"""What an episode's metrics need per step: the tool path, the grasp, the pour, the push."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass
from typing import Any, Final

import numpy as np

from langpolicy.constants import GRIPPER_CLOSE_THRESHOLD, N_JOINTS
from langpolicy.sim.env import TabletopEnv
from langpolicy.sim.variation import Push

PUSH_AT_FRACTION: Final[float] = 0.3
"""The push comes once the tool has covered this share of its distance to the target cup
(the paper's Fig. 4: "at around 30% of the distance to the goal")."""


def nearest_object(
    tool: np.ndarray, positions: Mapping[str, np.ndarray], exclude: Iterable[str] = ()
) -> str:
    """The object whose position is nearest the tool in the horizontal plane ("" if none)."""
    skip = set(exclude)
    best, best_d = "", np.inf
    for oid, pos in positions.items():
        if oid in skip:
            continue
        d = float(np.hypot(tool[0] - pos[0], tool[1] - pos[1]))
        if d < best_d:
            best, best_d = oid, d
    return best


@dataclass(frozen=True)
class Event:
    """Where the tool was at the grasp or at the pour, and which object it was over."""

    step: int  # control steps into the sub-task (1 = after the first command)
    tool: tuple[float, float, float]
    nearest: str  # the object nearest the tool in the horizontal plane (held cup excluded)
    target: str
    dst_cm: float  # horizontal distance from the tool point to the target's centre

    @property
    def correct(self) -> bool:
        return self.nearest == self.target

    def to_json(self) -> dict[str, Any]:
        return {**asdict(self), "tool": list(self.tool), "correct": self.correct}


def event_now(env: TabletopEnv, step: int, target: str, exclude: Iterable[str] = ()) -> Event:
    """An Event at the env's current state."""
    world = env.world
    assert world is not None
    tool = world.tool_position
    positions = {o.id: world.object_position(o.id) for o in world.scene.objects}
    goal = positions[target]
    return Event(
        step,
        (float(tool[0]), float(tool[1]), float(tool[2])),
        nearest_object(tool, positions, exclude),
        target,
        100.0 * float(np.hypot(tool[0] - goal[0], tool[1] - goal[1])),
    )


def push_due(start: np.ndarray, now: np.ndarray, target: np.ndarray, fraction: float) -> bool:
    """Whether the tool, from `start`, has covered `fraction` of its distance to `target`."""
    d0 = float(np.linalg.norm(start - target))
    return d0 > 0 and float(np.linalg.norm(now - target)) <= (1.0 - fraction) * d0


class EpisodeProbe:
    """Watches every control step of an episode (the runner calls it after each env.step).

    Records the tool point per sub-task step, the grasp (first pick command with g > 0.5),
    the pour (first particle of the target cup leaving it after the pour starts, settling
    included) and, with `push`, pushes the arm once during the pick.
    """

    def __init__(self, cup: str, bowl: str, push: Push | None = None) -> None:
        self.cup, self.bowl, self.push = cup, bowl, push
        self.tools: dict[str, list[list[float]]] = {"pick": [], "pour": []}
        self.grasp: Event | None = None
        self.pour: Event | None = None
        self.push_step: int | None = None
        self.push_wrench: list[float] | None = None
        self._start_tool: np.ndarray | None = None
        self._left_at_pour: int | None = None

    def start(self, name: str, env: TabletopEnv, info: Mapping[str, Any]) -> None:
        """Call at the start of a sub-task, with the env's latest info."""
        assert env.world is not None
        if name == "pick":
            self._start_tool = env.world.tool_position
        else:
            self._left_at_pour = int(info.get("particles", {}).get("left_cup", 0))

    def step(
        self,
        name: str,
        env: TabletopEnv,
        action: np.ndarray,
        info: Mapping[str, Any],
        steps: int,
        settling: bool = False,
    ) -> None:
        """After one env.step of sub-task `name` (`steps` so far; `settling`: after its end)."""
        world = env.world
        assert world is not None
        if not settling:
            self.tools[name].append([float(v) for v in world.tool_position])
        if name == "pick" and not settling:
            if self.grasp is None and float(action[N_JOINTS]) > GRIPPER_CLOSE_THRESHOLD:
                self.grasp = event_now(env, steps, self.cup)
            if self.push is not None and self.push_step is None and self._start_tool is not None:
                target = world.object_position(self.cup)
                if push_due(self._start_tool, world.tool_position, target, PUSH_AT_FRACTION):
                    self.push_wrench = env.push(self.push).tolist()
                    self.push_step = steps
        elif name == "pour" and self.pour is None and self._left_at_pour is not None:
            left = int(info.get("particles", {}).get("left_cup", 0))
            if left > self._left_at_pour:
                self.pour = event_now(env, steps, self.bowl, exclude=(self.cup,))

    def to_json(self) -> dict[str, Any]:
        return {
            "grasp": self.grasp.to_json() if self.grasp else None,
            "pour_event": self.pour.to_json() if self.pour else None,
            "push": None
            if self.push_step is None
            else {"step": self.push_step, "wrench": self.push_wrench},
        }

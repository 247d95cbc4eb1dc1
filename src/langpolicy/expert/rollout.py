"""Run the scripted expert in the env through env.step, record what was executed, verify it."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Final, Literal

import numpy as np

from langpolicy.errors import InvalidInputError
from langpolicy.expert.ik import IKSolver
from langpolicy.expert.planner import ExpertConfig, PlanningError, PourPlan, plan_pick
from langpolicy.sim.env import EnvConfig, TabletopEnv
from langpolicy.sim.scene import Scene
from langpolicy.sim.seeds import stream

STREAM_EXPERT: Final[int] = 3
SOME_STOP_FRACTION: Final[tuple[float, float]] = (0.04, 0.12)
"""For "some", the expert turns the cup back once this share (drawn per episode) has left;
what is still in flight lands on top, so the result falls in about 17-54% (median 0.35 on
40 training scenes). Centred in the "some" window of QDif (0.125-0.70) because a learned
policy pours more than the expert it imitates: with (0.08, 0.2) the expert's median was
0.50 and the shipped policy's 0.58, and 16 of its 19 missed "some" pours went past 0.70."""
ALL_STOP_FRACTION: Final[float] = 0.97
"""For "all", it holds at the peak until this share has left (or the hold runs out)."""
ALL_MAX_EXTRA_HOLD: Final[int] = 40
Status = Literal["ok", "blowup", "no-plan", "timeout"]


@dataclass
class SubtaskRecord:
    """One sub-task as executed: the image at its start and the 7-d states and commands."""

    name: str
    image: np.ndarray | None  # (H, W, 3) uint8, rendered at the start
    objects: list[dict[str, Any]]  # ground truth at the start: id, kind, ..., bbox
    states: np.ndarray  # (T, 7) state observed before each command
    commands: np.ndarray  # (T, 7) command sent
    success: bool
    frames: np.ndarray | None = None  # (T, H, W, 3) uint8 rendered before each command

    @property
    def length(self) -> int:
        return len(self.states)

    @property
    def phase(self) -> np.ndarray:
        """Phase labels: evenly 0..1 over the sub-task (T,)."""
        return np.linspace(0.0, 1.0, self.length)


@dataclass
class ExpertEpisode:
    """A whole demonstration: the pick, then the pour from wherever the pick ended."""

    scene: Scene
    pick: SubtaskRecord
    pour: SubtaskRecord
    particles: dict[str, Any] = field(default_factory=dict)
    status: Status = "ok"
    error: str = ""

    @property
    def success(self) -> bool:
        return self.status == "ok" and self.pick.success and self.pour.success

    @property
    def poured_fraction(self) -> float:
        total = int(self.particles.get("total", 0))
        return float(self.particles.get("left_cup", 0)) / total if total else 0.0


class _Recorder:
    def __init__(self, env: TabletopEnv, record_frames: bool = False) -> None:
        self.env = env
        self.states: list[np.ndarray] = []
        self.commands: list[np.ndarray] = []
        self.frames: list[np.ndarray] | None = [] if record_frames else None
        self.info: dict[str, Any] = {}

    def step(self, state: np.ndarray, command: np.ndarray) -> np.ndarray:
        if self.frames is not None:  # what the camera sees when the state is read
            self.frames.append(self.env.render())
        self.states.append(state.copy())
        self.commands.append(np.asarray(command, dtype=float).copy())
        state, _, terminated, truncated, self.info = self.env.step(command)
        if terminated:
            raise _StopEpisodeError("blowup", str(self.info.get("error", "")))
        if truncated:
            raise _StopEpisodeError("timeout", "episode ran past max_steps")
        return state

    def record(
        self, name: str, image: np.ndarray | None, objects: list[dict[str, Any]], success: bool
    ) -> SubtaskRecord:
        return SubtaskRecord(
            name,
            image,
            objects,
            np.array(self.states).reshape(-1, 7),
            np.array(self.commands).reshape(-1, 7),
            success,
            None if self.frames is None else np.array(self.frames, dtype=np.uint8),
        )


class _StopEpisodeError(Exception):
    def __init__(self, status: Status, message: str) -> None:
        super().__init__(message)
        self.status = status


def _start_of_subtask(
    env: TabletopEnv, record_images: bool
) -> tuple[np.ndarray | None, list[dict[str, Any]]]:
    image = env.render() if record_images else None
    return image, env.ground_truth() if record_images else []


def run_expert(
    scene: Scene,
    *,
    env: TabletopEnv | None = None,
    cfg: ExpertConfig | None = None,
    record_images: bool = True,
    record_frames: bool = False,
) -> ExpertEpisode:
    """Demonstrate `scene.task`: pick (ends once the 1 s hold succeeds), then pour.

    The expert acts only through ``env.step`` at 20 Hz. Its randomness comes from the
    scene seed's expert stream, so a seed's demonstration is reproducible. `record_frames`
    renders the camera before every command (about 30 ms a frame on a CPU).
    """
    env = env or TabletopEnv(EnvConfig(), render_mode=None)
    rng = stream(scene.seed, STREAM_EXPERT)
    state, _ = env.reset(options={"scene": scene})
    assert env.world is not None
    ik = IKSolver(env.world.model)
    empty = SubtaskRecord("pick", None, [], np.zeros((0, 7)), np.zeros((0, 7)), False)
    rec = _Recorder(env, record_frames)
    image, objects = _start_of_subtask(env, record_images)
    pick_rec, pour_rec = (
        empty,
        SubtaskRecord("pour", None, [], np.zeros((0, 7)), np.zeros((0, 7)), False),
    )
    try:
        for command in plan_pick(scene, ik, state[:6], rng, cfg):
            state = rec.step(state, command)
            if rec.info["pick_success"]:
                break
        pick_rec = rec.record("pick", image, objects, bool(rec.info.get("pick_success")))
        if not pick_rec.success:
            return ExpertEpisode(scene, pick_rec, pour_rec, rec.info.get("particles", {}))
        rec = _Recorder(env, record_frames)
        image, objects = _start_of_subtask(env, record_images)
        state = _pour(scene, ik, state, rng, cfg, rec)
        pour_rec = rec.record("pour", image, objects, bool(rec.info["pour_success"]))
    except _StopEpisodeError as stop:
        return ExpertEpisode(scene, pick_rec, pour_rec, {}, stop.status, str(stop))
    except PlanningError as err:
        return ExpertEpisode(scene, pick_rec, pour_rec, {}, "no-plan", str(err))
    return ExpertEpisode(scene, pick_rec, pour_rec, rec.info["particles"])


def _pour(
    scene: Scene,
    ik: IKSolver,
    state: np.ndarray,
    rng: np.random.Generator,
    cfg: ExpertConfig | None,
    rec: _Recorder,
) -> np.ndarray:
    plan = PourPlan(scene, ik, state[:6], rng, cfg)
    some = scene.task.quantity == "some"
    stop_at = float(rng.uniform(*SOME_STOP_FRACTION)) if some else ALL_STOP_FRACTION

    def poured() -> float:
        p = rec.info["particles"]
        return float(p["left_cup"]) / max(int(p["total"]), 1)

    for command in plan.carry:
        state = rec.step(state, command)
    row = len(plan.tilt) - 1
    for k, command in enumerate(plan.tilt):
        state = rec.step(state, command)
        if some and poured() >= stop_at:
            row = k
            break
    else:
        extra = 0 if some else ALL_MAX_EXTRA_HOLD
        for k in range(plan.hold_steps + extra):
            if (some or k >= plan.hold_steps) and poured() >= stop_at:
                break
            state = rec.step(state, plan.tilt[-1])
    for command in plan.untilt(row):
        state = rec.step(state, command)
    return state


def replay_states(episode: ExpertEpisode, env: TabletopEnv | None = None) -> tuple[bool, bool]:
    """Replay the recorded states as command targets (state t+1 at step t), as a policy
    that imitates perfectly would; returns (pick success, pour success)."""
    if episode.pick.length == 0:
        raise InvalidInputError("the episode has no recorded pick to replay")
    env = env or TabletopEnv(EnvConfig(), render_mode=None)
    env.reset(options={"scene": episode.scene})
    info: dict[str, Any] = {}
    for sub in (episode.pick, episode.pour):
        targets = np.concatenate([sub.states[1:], sub.commands[-1:]])  # (T, 7)
        for target in targets:
            _, _, terminated, _, info = env.step(target)
            if terminated:
                return bool(info.get("pick_success", False)), False
    # The pick detector is sticky: lagging one step behind the expert, the replay may
    # complete its 1 s hold during the first steps of the carry, while still held.
    return bool(info["pick_success"]), bool(info["pour_success"])

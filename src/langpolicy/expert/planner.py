"""Scripted pick and pour plans: tool-space waypoints through IK, smooth joint trajectories."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from langpolicy.errors import InvalidInputError
from langpolicy.expert.ik import IKSolver, side_grasp_rotation
from langpolicy.sim.scene import Scene


@dataclass(frozen=True)
class ExpertConfig:
    """Geometry and timing of the scripted expert (metres, degrees, control steps)."""

    grasp_height: float = 0.055
    pregrasp_back: float = 0.09
    approach_height: float = 0.22
    lift: float = 0.12
    carry_height: float = 0.25
    pour_height: float = 0.13
    """Tool height above the target bowl's rim while pouring."""
    lip_offset: float = 0.055
    """Horizontal offset of the tool from the bowl centre, so the cup's lip is above it."""
    tilt_some_deg: float = 100.0
    tilt_all_deg: float = 175.0
    close_steps: int = 12
    hold_steps: int = 22
    pour_hold_steps: int = 25
    speed_jitter: float = 0.15
    """Relative random change of every segment's duration (natural variation)."""
    offset_jitter: float = 0.008
    """Random approach offset (m)."""

    def __post_init__(self) -> None:
        if not 0.0 < self.tilt_some_deg < self.tilt_all_deg <= 200.0:
            raise InvalidInputError(
                "need 0 < tilt_some_deg < tilt_all_deg <= 200, got "
                f"{self.tilt_some_deg} and {self.tilt_all_deg}"
            )


class PlanningError(InvalidInputError):
    """No joint solution for a waypoint of the plan."""


def _minimum_jerk(n: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n + 1)[1:]
    return 10 * s**3 - 15 * s**4 + 6 * s**5  # (n,)


class _Builder:
    """Accumulates (T, 7) commands: joint targets + gripper command."""

    def __init__(self, ik: IKSolver, q0: np.ndarray, g0: float, rng: np.random.Generator,
                 cfg: ExpertConfig) -> None:
        self.ik, self.q, self.g, self.rng, self.cfg = ik, np.array(q0, float), g0, rng, cfg
        self.rows: list[np.ndarray] = []

    def _steps(self, n: int) -> int:
        return max(2, round(n * (1.0 + self.rng.uniform(-1, 1) * self.cfg.speed_jitter)))

    def _solve(self, p: np.ndarray, rot: np.ndarray) -> np.ndarray:
        res = self.ik.solve(p, rot, self.q)
        if not res.converged:
            raise PlanningError(f"no IK solution for tool at {np.round(p, 3).tolist()}")
        return res.qpos

    def joint_move(self, p: np.ndarray, rot: np.ndarray, n: int) -> None:
        """Smooth joint-space move to a tool pose."""
        q1 = self._solve(p, rot)
        for s in _minimum_jerk(self._steps(n)):
            self.rows.append(np.r_[self.q + s * (q1 - self.q), self.g])
        self.q = q1

    def line(self, p0: np.ndarray, p1: np.ndarray, rot0: np.ndarray, n: int,
             rot1: np.ndarray | None = None, tilt: tuple[float, float] | None = None,
             approach: np.ndarray | None = None) -> None:
        """Straight tool-space line (and optional tilt about the tool axis)."""
        for s in _minimum_jerk(self._steps(n)):
            p = p0 + s * (p1 - p0)
            rot = rot0 if tilt is None or approach is None else side_grasp_rotation(
                approach, tilt[0] + s * (tilt[1] - tilt[0]))
            self.q = self._solve(p, rot)
            self.rows.append(np.r_[self.q, self.g])

    def hold(self, n: int, g: float | None = None) -> None:
        if g is not None:
            self.g = g
        for _ in range(n):
            self.rows.append(np.r_[self.q, self.g])

    def array(self) -> np.ndarray:
        return np.array(self.rows)  # (T, 7)


def plan_pick(scene: Scene, ik: IKSolver, q_start: np.ndarray, rng: np.random.Generator,
              cfg: ExpertConfig | None = None) -> np.ndarray:
    """Approach the target cup from the robot's side, grasp, lift: (T, 7) commands."""
    c = cfg or ExpertConfig()
    cup = np.array(scene.object(scene.task.cup).position)
    u = cup[:2] / np.linalg.norm(cup[:2])  # approach direction, radial from the base
    rot = side_grasp_rotation(u)
    jitter = rng.uniform(-1, 1, 2) * c.offset_jitter
    grasp = np.r_[cup[:2] + jitter * [0.3, 1.0] * np.array([1, 1]), c.grasp_height]
    above = np.r_[cup[:2] - c.pregrasp_back * u, c.approach_height]
    pre = np.r_[cup[:2] - c.pregrasp_back * u, c.grasp_height]
    b = _Builder(ik, q_start, 0.0, rng, c)
    b.joint_move(above, rot, 30)
    b.line(above, pre, rot, 14)
    b.line(pre, grasp, rot, 20)
    b.hold(c.close_steps, g=1.0)
    b.line(grasp, grasp + [0, 0, c.lift], rot, 15)
    b.hold(c.hold_steps)
    return b.array()


def plan_pour(scene: Scene, ik: IKSolver, q_start: np.ndarray, rng: np.random.Generator,
              cfg: ExpertConfig | None = None) -> np.ndarray:
    """From a held, lifted cup: carry beside the target bowl, tilt, hold, return upright."""
    c = cfg or ExpertConfig()
    bowl_obj = scene.object(scene.task.bowl)
    bowl = np.array(bowl_obj.position)
    tool0, _ = ik.forward(q_start)
    v = bowl[:2] / np.linalg.norm(bowl[:2])
    base_tilt = c.tilt_some_deg if scene.task.quantity == "some" else c.tilt_all_deg
    tilt = np.deg2rad(base_tilt + rng.uniform(-4, 4))
    lip_dir = -side_grasp_rotation(v, tilt)[:, 0]  # where the cup's opening points
    lip_xy = lip_dir[:2] / max(np.linalg.norm(lip_dir[:2]), 1e-6)
    pour = np.r_[bowl[:2] - c.lip_offset * lip_xy, bowl_obj.cls.height + c.pour_height]
    up = np.r_[tool0[:2], c.carry_height]
    start_rot = side_grasp_rotation(tool0[:2] / np.linalg.norm(tool0[:2]))
    b = _Builder(ik, q_start, 1.0, rng, c)
    b.line(tool0, up, start_rot, 10)
    b.joint_move(pour, side_grasp_rotation(v), 40)
    b.line(pour, pour, side_grasp_rotation(v), 30, tilt=(0.0, tilt), approach=v)
    b.hold(c.pour_hold_steps)
    b.line(pour, pour, side_grasp_rotation(v), 20, tilt=(tilt, 0.0), approach=v)
    b.hold(10)
    return b.array()

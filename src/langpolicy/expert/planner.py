"""Scripted pick and pour plans: tool-space waypoints through IK, smooth joint trajectories."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from langpolicy.errors import InvalidInputError
from langpolicy.expert.ik import IKSolver, side_grasp_rotation
from langpolicy.sim.scene import Scene, corridor_clearance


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
    tilt_some_deg: float = 130.0
    """Largest tilt of a "some" pour; it usually turns back well before (see rollout)."""
    some_creep_from_deg: float = 75.0
    some_creep_deg_per_step: float = 1.0
    tilt_all_deg: float = 175.0
    close_steps: int = 12
    hold_steps: int = 22
    pour_hold_steps: int = 25
    tilt_steps: int = 30
    untilt_steps: int = 7
    speed_jitter: float = 0.15
    """Relative random change of every segment's duration (natural variation)."""
    offset_jitter: float = 0.008
    """Random approach offset (m)."""
    tilt_jitter_deg: float = 1.5
    """Random change of the pour tilt; "some" is sensitive to it (spilling starts ~85 deg)."""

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

    def __init__(
        self, ik: IKSolver, q0: np.ndarray, g0: float, rng: np.random.Generator, cfg: ExpertConfig
    ) -> None:
        self.ik, self.q, self.g, self.rng, self.cfg = ik, np.array(q0, float), g0, rng, cfg
        self.rows: list[np.ndarray] = []

    def steps(self, n: int) -> int:
        return max(2, round(n * (1.0 + self.rng.uniform(-1, 1) * self.cfg.speed_jitter)))

    def solve(self, p: np.ndarray, rot: np.ndarray) -> np.ndarray:
        res = self.ik.solve(p, rot, self.q)
        if not res.converged:
            raise PlanningError(f"no IK solution for tool at {np.round(p, 3).tolist()}")
        return res.qpos

    def joint_move(self, p: np.ndarray, rot: np.ndarray, n: int) -> None:
        """Smooth joint-space move to a tool pose."""
        q1 = self.solve(p, rot)
        for s in _minimum_jerk(self.steps(n)):
            self.rows.append(np.r_[self.q + s * (q1 - self.q), self.g])
        self.q = q1

    def line(
        self,
        p0: np.ndarray,
        p1: np.ndarray,
        rot0: np.ndarray,
        n: int,
        rot1: np.ndarray | None = None,
        tilt: tuple[float, float] | None = None,
        approach: np.ndarray | None = None,
    ) -> None:
        """Straight tool-space line (and optional tilt about the tool axis)."""
        for s in _minimum_jerk(self.steps(n)):
            p = p0 + s * (p1 - p0)
            rot = (
                rot0
                if tilt is None or approach is None
                else side_grasp_rotation(approach, tilt[0] + s * (tilt[1] - tilt[0]))
            )
            self.q = self.solve(p, rot)
            self.rows.append(np.r_[self.q, self.g])

    def hold(self, n: int, g: float | None = None) -> None:
        if g is not None:
            self.g = g
        for _ in range(n):
            self.rows.append(np.r_[self.q, self.g])

    def array(self) -> np.ndarray:
        return np.array(self.rows)  # (T, 7)


APPROACH_OFFSETS_DEG = (0.0, -30.0, 30.0, -60.0, 60.0)
"""Approach directions tried, relative to radial; multiples of 30 degrees keep the
fingers on the cup's flat facets (12 facets, turned to face the robot)."""


def approach_clearance(scene: Scene, cup_id: str, direction: np.ndarray, back: float) -> float:
    """Free space (m) between the gripper's approach corridor and the nearest other object."""
    others = [(o.position, o.cls.radius) for o in scene.objects if o.id != cup_id]
    # The palm trails the tool point by 4 cm.
    return corridor_clearance(scene.object(cup_id).position, direction, others, back + 0.04)


def choose_approach(
    scene: Scene, ik: IKSolver, q_start: np.ndarray, cfg: ExpertConfig | None = None
) -> np.ndarray:
    """The reachable approach direction (unit xy) with the most clearance, radial first."""
    c = cfg or ExpertConfig()
    cup = np.array(scene.object(scene.task.cup).position)
    radial = np.arctan2(cup[1], cup[0])
    best: tuple[float, np.ndarray] | None = None
    for k, offset in enumerate(APPROACH_OFFSETS_DEG):
        a = radial + np.deg2rad(offset)
        u = np.array([np.cos(a), np.sin(a)])
        clearance = approach_clearance(scene, scene.task.cup, u, c.pregrasp_back)
        score = min(clearance, 0.03) - 0.001 * k  # enough room is enough: prefer radial
        if best is not None and score <= best[0]:
            continue
        pre = np.r_[cup[:2] - c.pregrasp_back * u, c.grasp_height]
        rot = side_grasp_rotation(u)
        if (
            ik.solve(pre, rot, q_start).converged
            and ik.solve(np.r_[cup[:2], c.grasp_height], rot, q_start).converged
        ):
            best = (score, u)
    if best is None:
        raise PlanningError(f"no reachable approach to {scene.task.cup}")
    return best[1]


def plan_pick(
    scene: Scene,
    ik: IKSolver,
    q_start: np.ndarray,
    rng: np.random.Generator,
    cfg: ExpertConfig | None = None,
) -> np.ndarray:
    """Approach the target cup along the clearest direction, grasp, lift: (T, 7) commands."""
    c = cfg or ExpertConfig()
    cup = np.array(scene.object(scene.task.cup).position)
    u = choose_approach(scene, ik, q_start, c)
    rot = side_grasp_rotation(u)
    # Natural variation: mostly along the approach; sideways only a little, since a finger
    # that meets the cup first pushes it.
    lateral = np.array([-u[1], u[0]])
    along, side = rng.uniform(-1, 1, 2) * c.offset_jitter * np.array([1.0, 0.25])
    grasp = np.r_[cup[:2] + along * u + side * lateral, c.grasp_height]
    above = np.r_[cup[:2] - c.pregrasp_back * u, c.approach_height]
    pre = np.r_[cup[:2] - c.pregrasp_back * u, c.grasp_height]
    b = _Builder(ik, q_start, 0.0, rng, c)
    b.joint_move(above, rot, 30)
    b.line(above, pre, rot, 14)
    b.line(pre, grasp, rot, 20)
    b.hold(c.close_steps, g=1.0)
    b.line(grasp, grasp + np.array([0.0, 0.0, c.lift]), rot, 15)
    b.hold(c.hold_steps)
    return b.array()


class PourPlan:
    """The pour as parts, so that a rollout can stop tilting early ("some") and return.

    `carry` lifts the cup and moves it beside the bowl; `tilt` turns the wrist to the pour
    angle (`angles[k]` is the angle its row k reaches); `untilt(k)` returns upright from
    tilt row k and idles.
    """

    def __init__(
        self,
        scene: Scene,
        ik: IKSolver,
        q_start: np.ndarray,
        rng: np.random.Generator,
        cfg: ExpertConfig | None = None,
    ) -> None:
        c = cfg or ExpertConfig()
        self.cfg, self._ik, self._rng = c, ik, rng
        bowl_obj = scene.object(scene.task.bowl)
        bowl = np.array(bowl_obj.position)
        tool0, rot0 = ik.forward(q_start)
        v = bowl[:2] / np.linalg.norm(bowl[:2])
        base_tilt = c.tilt_some_deg if scene.task.quantity == "some" else c.tilt_all_deg
        self.max_angle = float(np.deg2rad(base_tilt + rng.uniform(-1, 1) * c.tilt_jitter_deg))
        lip_dir = -side_grasp_rotation(v, self.max_angle)[:, 0]  # where the opening points
        lip_xy = lip_dir[:2] / max(float(np.linalg.norm(lip_dir[:2])), 1e-6)
        self._pose = np.r_[bowl[:2] - c.lip_offset * lip_xy, bowl_obj.cls.height + c.pour_height]
        self._v = v
        b = _Builder(ik, q_start, 1.0, rng, c)
        b.line(tool0, np.r_[tool0[:2], c.carry_height], rot0, 10)
        b.joint_move(self._pose, side_grasp_rotation(v), 40)
        self.carry = b.array()  # (Tc, 7)
        n_tilt = b.steps(c.tilt_steps)
        if scene.task.quantity == "some":
            # Smoothly to just before the spill angle, then creep on: the rollout turns
            # back once enough has left, wherever this cup's threshold happens to be.
            start = np.deg2rad(c.some_creep_from_deg)
            creep = np.deg2rad(c.some_creep_deg_per_step)
            self.angles = np.concatenate(
                [
                    start * _minimum_jerk(n_tilt),
                    np.arange(start + creep, self.max_angle + 1e-9, creep),
                ]
            )
        else:
            self.angles = self.max_angle * _minimum_jerk(n_tilt)  # (Tt,)
        tilt_rows = []
        for a in self.angles:
            b.q = b.solve(self._pose, side_grasp_rotation(v, float(a)))
            tilt_rows.append(np.r_[b.q, 1.0])
        self.tilt = np.array(tilt_rows)  # (Tt, 7)
        self.hold_steps = c.pour_hold_steps

    def untilt(self, from_row: int) -> np.ndarray:
        """Back upright from tilt row `from_row`, then idle: (Tu, 7) commands."""
        angle = float(self.angles[from_row])
        q = self.tilt[from_row, :6]
        b = _Builder(self._ik, q, 1.0, self._rng, self.cfg)
        # Back fast: for "some" the flow must stop soon after the expert decides it's enough.
        steps = max(4, round(self.cfg.untilt_steps * angle / max(self.max_angle, 1e-6)))
        b.line(
            self._pose,
            self._pose,
            side_grasp_rotation(self._v),
            steps,
            tilt=(angle, 0.0),
            approach=self._v,
        )
        b.hold(10)
        return b.array()

    def full(self) -> np.ndarray:
        """The open-loop pour: carry, tilt, hold at the peak, return: (T, 7) commands."""
        hold = np.repeat(self.tilt[-1:], self.hold_steps, axis=0)
        return np.concatenate([self.carry, self.tilt, hold, self.untilt(len(self.tilt) - 1)])


def plan_pour(
    scene: Scene,
    ik: IKSolver,
    q_start: np.ndarray,
    rng: np.random.Generator,
    cfg: ExpertConfig | None = None,
) -> np.ndarray:
    """From a held, lifted cup: carry beside the target bowl, tilt, hold, return upright."""
    return PourPlan(scene, ik, q_start, rng, cfg).full()

"""Success detectors: pick (held, lifted, stable) and pour (where every particle went)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Final

import numpy as np

from langpolicy.constants import CONTROL_HZ, GRIPPER_CLOSE_THRESHOLD
from langpolicy.sim.objects import BOWL_WALL, CUP_HEIGHT, CUP_INNER_RADIUS
from langpolicy.sim.scene import PlacedObject
from langpolicy.sim.world import World

PICK_MIN_LIFT_M: Final[float] = 0.05
"""The held cup must be lifted at least this far above where it stood."""
PICK_HOLD_S: Final[float] = 1.0
"""...and stay held and lifted this long."""
POUR_MIN_LEFT_FRACTION: Final[float] = 0.10
"""Pour success needs at least this share of the cup's particles to have left it..."""
POUR_MIN_IN_TARGET_FRACTION: Final[float] = 0.5
"""...and more than this share of those that left to be in the target bowl."""

SUCCESS_CONSTANTS: Final[dict[str, float]] = {
    "pick_min_lift_m": PICK_MIN_LIFT_M,
    "pick_hold_s": PICK_HOLD_S,
    "pour_min_left_fraction": POUR_MIN_LEFT_FRACTION,
    "pour_min_in_target_fraction": POUR_MIN_IN_TARGET_FRACTION,
}
"""Echoed in every metrics file, so a figure always says which rule produced it."""


@dataclass(frozen=True)
class ParticleCounts:
    """Where the particles of one cup are: still in it, in each bowl, elsewhere."""

    total: int
    in_cup: int
    in_bowl: dict[str, int] = field(default_factory=dict)

    @property
    def left_cup(self) -> int:
        return self.total - self.in_cup

    @property
    def elsewhere(self) -> int:
        """Left the cup and in no bowl (table, floor, flying)."""
        return self.left_cup - sum(self.in_bowl.values())

    def pour_success(self, target_bowl: str) -> bool:
        if self.total == 0 or self.left_cup < POUR_MIN_LEFT_FRACTION * self.total:
            return False
        return self.in_bowl.get(target_bowl, 0) > POUR_MIN_IN_TARGET_FRACTION * self.left_cup

    def as_dict(self, target_bowl: str | None = None) -> dict[str, object]:
        out: dict[str, object] = {
            "total": self.total,
            "in_cup": self.in_cup,
            "left_cup": self.left_cup,
            "in_bowl": dict(self.in_bowl),
            "elsewhere": self.elsewhere,
        }
        if target_bowl is not None:
            out["in_target"] = self.in_bowl.get(target_bowl, 0)
            out["pour_success"] = self.pour_success(target_bowl)
        return out


def _inside_bowl(points: np.ndarray, bowl: PlacedObject) -> np.ndarray:
    local = points[:, :2] - np.asarray(bowl.position[:2])
    c, s = np.cos(bowl.yaw), np.sin(bowl.yaw)
    local = local @ np.array([[c, -s], [s, c]])  # world -> bowl frame
    if bowl.cls.shape == "square":
        inner = bowl.cls.radius / np.sqrt(2.0) - BOWL_WALL
        inside = (np.abs(local) < inner).all(axis=1)
    else:
        inside = np.hypot(local[:, 0], local[:, 1]) < bowl.cls.radius - BOWL_WALL
    return inside & (points[:, 2] < bowl.cls.height + 0.01) & (points[:, 2] > -0.02)


def count_particles(world: World, cup_id: str) -> ParticleCounts:
    """Classify every particle that started in `cup_id`."""
    pts = world.particle_positions(cup_id)  # (n, 3)
    local = (pts - world.object_position(cup_id)) @ world.object_rotation(cup_id)
    in_cup = (
        (np.hypot(local[:, 0], local[:, 1]) < CUP_INNER_RADIUS + 0.002)
        & (local[:, 2] > -0.005)
        & (local[:, 2] < CUP_HEIGHT + 0.005)
    )
    in_bowl = {}
    for bowl in world.scene.bowls:
        in_bowl[bowl.id] = int((_inside_bowl(pts, bowl) & ~in_cup).sum())
    return ParticleCounts(total=len(pts), in_cup=int(in_cup.sum()), in_bowl=in_bowl)


def fingers_touch(world: World, object_id: str) -> tuple[bool, bool]:
    """Whether the left and the right finger are in contact with `object_id`."""
    d, m = world.data, world.model
    body = world.object_body[object_id]
    left = right = False
    g1, g2 = d.contact.geom1[: d.ncon], d.contact.geom2[: d.ncon]
    b1, b2 = m.geom_bodyid[g1], m.geom_bodyid[g2]
    fl, fr = world.finger_geoms
    for a, b, ga, gb in zip(b1, b2, g1, g2, strict=True):
        if a == body:
            left |= gb == fl
            right |= gb == fr
        elif b == body:
            left |= ga == fl
            right |= ga == fr
    return left, right


def tool_distances(world: World) -> dict[str, float]:
    """Distance (m) from the tool point to each object's centre of footprint."""
    tool = world.tool_position
    return {
        o.id: float(np.linalg.norm(tool - world.object_position(o.id))) for o in world.scene.objects
    }


class PickDetector:
    """Pick success: the cup is held by both fingers, lifted >= 5 cm, for 1 s in a row."""

    def __init__(self, world: World, cup_id: str) -> None:
        self.world = world
        self.cup_id = cup_id
        self.rest_height = float(world.object_position(cup_id)[2])
        self.needed_steps = round(PICK_HOLD_S * CONTROL_HZ)
        self.streak = 0
        self.succeeded = False
        self.last_held = self.held()
        self.last_lift = self.lift()
        """The readings of the latest update (or of the start), so nobody reads them twice."""

    def held(self) -> bool:
        left, right = fingers_touch(self.world, self.cup_id)
        return left and right and self.world.gripper_command > GRIPPER_CLOSE_THRESHOLD

    def lift(self) -> float:
        return float(self.world.object_position(self.cup_id)[2] - self.rest_height)

    def update(self) -> bool:
        """Call once per control step; returns whether the pick has succeeded so far."""
        self.last_held, self.last_lift = self.held(), self.lift()
        if self.last_held and self.last_lift >= PICK_MIN_LIFT_M:
            self.streak += 1
        else:
            self.streak = 0
        self.succeeded |= self.streak >= self.needed_steps
        return self.succeeded

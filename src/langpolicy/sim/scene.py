"""Scene: which objects stand where and which sequential task the seed draws."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Final, Literal

import numpy as np

from langpolicy.constants import QUANTITIES
from langpolicy.errors import InvalidInputError, unknown
from langpolicy.sim.objects import (
    BOWL_CLASSES,
    CUP_CLASSES,
    ObjectClass,
    object_class,
)
from langpolicy.sim.seeds import stream, validate_seed

Quantity = Literal["some", "all"]

# Workspace: an annulus sector in front of the robot base (polar, metres / radians).
R_MIN: Final[float] = 0.50
R_MAX: Final[float] = 0.80
THETA_MAX: Final[float] = np.deg2rad(55.0)
CLEARANCE: Final[float] = 0.07
"""Free space kept between object footprints, so the gripper fits between them."""
GRIPPER_HALF_WIDTH: Final[float] = 0.065
"""Half the width of the open gripper across its closing axis (m), with a margin."""
APPROACH_CORRIDOR: Final[float] = 0.13
"""Length (m) of the straight radial approach kept free in front of every cup: the expert's
pre-grasp distance (0.09) and the palm behind the tool point (0.04)."""
CORRIDOR_MARGIN: Final[float] = 0.03
"""Free space (m) between that corridor and any other object's footprint."""
STREAM_LAYOUT: Final[int] = 0
STREAM_TASK: Final[int] = 1
MAX_OBJECTS: Final[int] = 6


@dataclass(frozen=True)
class Task:
    """The sequential task: pick `cup`, then pour `quantity` of it into `bowl`."""

    cup: str
    bowl: str
    quantity: Quantity

    def __post_init__(self) -> None:
        if object_class(self.cup).kind != "cup":
            raise InvalidInputError(f"task cup must be a cup id, got {self.cup!r}")
        if object_class(self.bowl).kind != "bowl":
            raise InvalidInputError(f"task bowl must be a bowl id, got {self.bowl!r}")
        if self.quantity not in QUANTITIES:
            raise unknown("quantity", self.quantity, QUANTITIES)


@dataclass(frozen=True)
class PlacedObject:
    """An object instance on the table: class, position of its base centre (m), yaw (rad)."""

    cls: ObjectClass
    position: tuple[float, float, float]
    yaw: float = 0.0

    @property
    def id(self) -> str:
        return self.cls.id


@dataclass(frozen=True)
class Scene:
    """Everything a seed decides: the objects and where they stand, and the task."""

    seed: int
    objects: tuple[PlacedObject, ...]
    task: Task
    meta: dict[str, Any] = field(default_factory=dict, compare=False)

    def object(self, object_id: str) -> PlacedObject:
        for obj in self.objects:
            if obj.id == object_id:
                return obj
        raise unknown("object id in this scene", object_id, self.ids)

    @property
    def ids(self) -> tuple[str, ...]:
        return tuple(o.id for o in self.objects)

    @property
    def cups(self) -> tuple[PlacedObject, ...]:
        return tuple(o for o in self.objects if o.cls.kind == "cup")

    @property
    def bowls(self) -> tuple[PlacedObject, ...]:
        return tuple(o for o in self.objects if o.cls.kind == "bowl")

    def with_task(
        self, cup: str | None = None, bowl: str | None = None, quantity: str | None = None
    ) -> Scene:
        """The same layout with parts of the task overridden; targets must be in the scene."""
        cup_id = cup if cup is not None else self.task.cup
        bowl_id = bowl if bowl is not None else self.task.bowl
        for oid in (cup_id, bowl_id):
            if oid not in self.ids:
                raise unknown("target (not in this scene)", oid, self.ids)
        q = quantity if quantity is not None else self.task.quantity
        return replace(self, task=Task(cup_id, bowl_id, q))  # type: ignore[arg-type]


@dataclass(frozen=True)
class SceneConfig:
    """How scenes are sampled."""

    min_cups: int = 1
    max_cups: int = 2
    min_bowls: int = 1
    max_bowls: int = 4
    ambiguity: float = 0.5
    """Probability that the bowls are drawn to share one feature (colour, size or shape)."""
    radial_corridors: bool = True
    """Keep every cup's straight approach from the base free, so the expert always grasps
    radially: otherwise its approach depends on where obstacles stand, which the policy,
    seeing only the attended object, cannot know (it then learns a blurred average)."""

    def __post_init__(self) -> None:
        if not 1 <= self.min_cups <= self.max_cups <= len(CUP_CLASSES):
            raise InvalidInputError(
                f"cups: need 1 <= min_cups <= max_cups <= 3, got {self.min_cups}..{self.max_cups}"
            )
        if not 1 <= self.min_bowls <= self.max_bowls:
            raise InvalidInputError(
                f"bowls: need 1 <= min_bowls <= max_bowls, got {self.min_bowls}..{self.max_bowls}"
            )
        if self.max_cups + self.max_bowls > MAX_OBJECTS:
            raise InvalidInputError(
                f"max_cups + max_bowls must be <= {MAX_OBJECTS}, got "
                f"{self.max_cups} + {self.max_bowls}"
            )
        if not 0.0 <= self.ambiguity <= 1.0:
            raise InvalidInputError(f"ambiguity must be in [0, 1], got {self.ambiguity}")


def _choose_bowls(n: int, ambiguity: float, rng: np.random.Generator) -> list[ObjectClass]:
    if rng.random() < ambiguity and n >= 2:
        feature = ("color", "size", "shape")[int(rng.integers(3))]
        value = getattr(BOWL_CLASSES[int(rng.integers(len(BOWL_CLASSES)))], feature)
        sharing = [c for c in BOWL_CLASSES if getattr(c, feature) == value]
        others = [c for c in BOWL_CLASSES if getattr(c, feature) != value]
        k = min(len(sharing), max(2, int(rng.integers(2, n + 1))))
        chosen = [sharing[i] for i in rng.choice(len(sharing), size=k, replace=False)]
        rest = [others[i] for i in rng.choice(len(others), size=n - k, replace=False)]
        return chosen + rest
    return [BOWL_CLASSES[i] for i in rng.choice(len(BOWL_CLASSES), size=n, replace=False)]


def segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Distance from point p to the segment a-b (2-d)."""
    ab = b - a
    t = float(np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * ab)))


def corridor_clearance(
    xy: Sequence[float],
    direction: np.ndarray,
    others: Sequence[tuple[Sequence[float], float]],
    length: float = APPROACH_CORRIDOR,
) -> float:
    """Free space (m) between the gripper's corridor reaching `xy` along the unit
    `direction` over `length`, and the nearest of `others` (centre, footprint radius)."""
    end = np.asarray(xy[:2], dtype=float)
    start = end - length * direction
    worst = np.inf
    for centre, radius in others:
        d = segment_distance(np.asarray(centre[:2], dtype=float), start, end)
        worst = min(worst, d - radius - GRIPPER_HALF_WIDTH)
    return float(worst)


def _corridors_clear(classes: Sequence[ObjectClass], xys: Sequence[tuple[float, float]]) -> bool:
    for i, cls in enumerate(classes):
        if cls.kind != "cup":
            continue
        radial = np.asarray(xys[i]) / np.hypot(*xys[i])
        others = [(xys[j], classes[j].radius) for j in range(len(classes)) if j != i]
        if corridor_clearance(xys[i], radial, others) < CORRIDOR_MARGIN:
            return False
    return True


def _place(
    classes: Sequence[ObjectClass], rng: np.random.Generator, max_tries: int = 2000
) -> list[tuple[float, float]]:
    # Largest first: rejection sampling then rarely gets stuck.
    order = sorted(range(len(classes)), key=lambda i: -classes[i].radius)
    placed: dict[int, tuple[float, float]] = {}
    for i in order:
        for _ in range(max_tries):
            r = np.sqrt(rng.uniform(R_MIN**2, R_MAX**2))  # uniform over the area
            theta = rng.uniform(-THETA_MAX, THETA_MAX)
            xy = (float(r * np.cos(theta)), float(r * np.sin(theta)))
            if all(
                np.hypot(xy[0] - p[0], xy[1] - p[1])
                >= classes[i].radius + classes[j].radius + CLEARANCE
                for j, p in placed.items()
            ):
                placed[i] = xy
                break
        else:
            raise RuntimeError("scene placement failed")  # caller retries with a fresh draw
    return [placed[i] for i in range(len(classes))]


def sample_scene(seed: int, config: SceneConfig | None = None) -> Scene:
    """The scene of `seed`: layout from one random stream, the task from another."""
    seed = validate_seed(seed)
    cfg = config or SceneConfig()
    rng = stream(seed, STREAM_LAYOUT)
    while True:
        n_cups = int(rng.integers(cfg.min_cups, cfg.max_cups + 1))
        n_bowls = int(rng.integers(cfg.min_bowls, cfg.max_bowls + 1))
        cups = [CUP_CLASSES[i] for i in rng.choice(len(CUP_CLASSES), size=n_cups, replace=False)]
        classes = cups + _choose_bowls(n_bowls, cfg.ambiguity, rng)
        try:
            xys = _place(classes, rng)
        except RuntimeError:
            continue
        if not cfg.radial_corridors or _corridors_clear(classes, xys):
            break
    objects = []
    for cls, (x, y) in zip(classes, xys, strict=True):
        if cls.kind == "cup":
            # A cup's faceted wall faces the robot base, so the fingers meet flat faces.
            yaw = float(np.arctan2(y, x))
        elif cls.shape == "square":
            yaw = float(rng.uniform(-np.pi / 4, np.pi / 4))
        else:
            yaw = 0.0
        objects.append(PlacedObject(cls, (x, y, 0.0), yaw))
    task_rng = stream(seed, STREAM_TASK)
    cup_objs = [o for o in objects if o.cls.kind == "cup"]
    bowl_objs = [o for o in objects if o.cls.kind == "bowl"]
    task = Task(
        cup=cup_objs[int(task_rng.integers(len(cup_objs)))].id,
        bowl=bowl_objs[int(task_rng.integers(len(bowl_objs)))].id,
        quantity=QUANTITIES[int(task_rng.integers(len(QUANTITIES)))],  # type: ignore[arg-type]
    )
    return Scene(seed=seed, objects=tuple(objects), task=task)

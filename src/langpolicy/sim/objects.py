"""The 23 object classes of the benchmark (3 cups, 20 bowls): ids, geometry, colours."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final, Literal

from langpolicy.constants import BOWL_COLORS, BOWL_SHAPES, BOWL_SIZES, CUP_COLORS
from langpolicy.errors import unknown

Kind = Literal["cup", "bowl"]

COLOR_RGBA: Final[dict[str, tuple[float, float, float, float]]] = {
    "red": (0.85, 0.12, 0.10, 1.0),
    "green": (0.12, 0.68, 0.18, 1.0),
    "blue": (0.12, 0.28, 0.90, 1.0),
    "yellow": (0.95, 0.82, 0.10, 1.0),
    "pink": (0.98, 0.45, 0.75, 1.0),
}

# Cup geometry (metres). Walls of >= 5 mm keep the side grasp from crushing through.
CUP_INNER_RADIUS: Final[float] = 0.030
CUP_WALL: Final[float] = 0.006
CUP_HEIGHT: Final[float] = 0.100
CUP_BOTTOM: Final[float] = 0.008

# Bowl geometry per size: (outer half-extent, wall height). Walls 6 mm.
BOWL_GEOMETRY: Final[dict[str, tuple[float, float]]] = {
    "large": (0.095, 0.055),
    "small": (0.068, 0.045),
}
BOWL_WALL: Final[float] = 0.006
BOWL_BOTTOM: Final[float] = 0.006


@dataclass(frozen=True)
class ObjectClass:
    """One of the 23 object classes; `id` is also the stable scene id of its instance."""

    id: str
    kind: Kind
    color: str
    size: str | None
    shape: str | None
    index: int

    @property
    def rgba(self) -> tuple[float, float, float, float]:
        return COLOR_RGBA[self.color]

    @property
    def radius(self) -> float:
        """Outer half-extent of the footprint (m): circumradius for square bowls."""
        if self.kind == "cup":
            return CUP_INNER_RADIUS + CUP_WALL
        half = BOWL_GEOMETRY[self.size or "large"][0]
        return half * (2**0.5) if self.shape == "square" else half

    @property
    def height(self) -> float:
        if self.kind == "cup":
            return CUP_HEIGHT
        return BOWL_GEOMETRY[self.size or "large"][1]

    @property
    def class_value(self) -> float:
        """The class as its index scaled to [0, 1] (the paper's f^o)."""
        return self.index / (len(OBJECT_CLASSES) - 1)

    def features(self) -> dict[str, str | None]:
        """The visual features language can name: color, size, shape."""
        return {"color": self.color, "size": self.size, "shape": self.shape}


def _build_classes() -> tuple[ObjectClass, ...]:
    classes: list[ObjectClass] = []
    for color in CUP_COLORS:
        classes.append(ObjectClass(f"cup-{color}", "cup", color, None, None, len(classes)))
    for size in BOWL_SIZES:
        for shape in BOWL_SHAPES:
            for color in BOWL_COLORS:
                cid = f"bowl-{size}-{shape}-{color}"
                classes.append(ObjectClass(cid, "bowl", color, size, shape, len(classes)))
    return tuple(classes)


OBJECT_CLASSES: Final[tuple[ObjectClass, ...]] = _build_classes()
OBJECT_IDS: Final[tuple[str, ...]] = tuple(c.id for c in OBJECT_CLASSES)
CUP_CLASSES: Final[tuple[ObjectClass, ...]] = tuple(c for c in OBJECT_CLASSES if c.kind == "cup")
BOWL_CLASSES: Final[tuple[ObjectClass, ...]] = tuple(c for c in OBJECT_CLASSES if c.kind == "bowl")
_BY_ID: Final[dict[str, ObjectClass]] = {c.id: c for c in OBJECT_CLASSES}


def object_class(object_id: str) -> ObjectClass:
    """Look up a class by id (e.g. ``bowl-small-square-green``); ValueError lists valid ids."""
    try:
        return _BY_ID[object_id]
    except (KeyError, TypeError):
        raise unknown("object id", object_id, OBJECT_IDS) from None

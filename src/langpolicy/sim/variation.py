"""Variations for the generalization tests: illumination, appearance, an external push."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final, Literal

import mujoco
import numpy as np

from langpolicy.errors import unknown

LightingRange = Literal["train", "heldout"]
LIGHTING_RANGES: Final[tuple[str, ...]] = ("train", "heldout")

# Training and held-out ranges do not overlap in intensity, elevation or tint.
_TRAIN_INTENSITY: Final[tuple[float, float]] = (0.55, 0.85)
_HELDOUT_INTENSITY: Final[tuple[tuple[float, float], ...]] = ((0.18, 0.38), (1.05, 1.3))
_TRAIN_ELEVATION_DEG: Final[tuple[float, float]] = (60.0, 90.0)
_HELDOUT_ELEVATION_DEG: Final[tuple[float, float]] = (20.0, 45.0)
_TRAIN_TINT: Final[tuple[float, float]] = (0.0, 0.08)
_HELDOUT_TINT: Final[tuple[float, float]] = (0.2, 0.4)


@dataclass(frozen=True)
class Illumination:
    """The key light: diffuse intensity, direction (unit, pointing down), colour, ambient."""

    intensity: float
    direction: tuple[float, float, float]
    color: tuple[float, float, float]
    ambient: float

    def apply(self, model: mujoco.MjModel) -> None:
        key = model.light("key").id
        model.light_diffuse[key] = self.intensity * np.asarray(self.color)
        model.light_dir[key] = self.direction
        model.vis.headlight.ambient[:] = self.ambient


DEFAULT_ILLUMINATION: Final[Illumination] = Illumination(
    0.7, (0.0, 0.0, -1.0), (1.0, 1.0, 1.0), 0.25
)


def sample_illumination(rng: np.random.Generator, lighting: str = "train") -> Illumination:
    """Draw lighting from the training range or the held-out one."""
    if lighting not in LIGHTING_RANGES:
        raise unknown("lighting range", lighting, LIGHTING_RANGES)
    if lighting == "train":
        intensity = rng.uniform(*_TRAIN_INTENSITY)
        elev = np.deg2rad(rng.uniform(*_TRAIN_ELEVATION_DEG))
        tint = rng.uniform(*_TRAIN_TINT, size=3)
        ambient = rng.uniform(0.2, 0.3)
    else:
        low_high = _HELDOUT_INTENSITY[int(rng.integers(len(_HELDOUT_INTENSITY)))]
        intensity = rng.uniform(*low_high)
        elev = np.deg2rad(rng.uniform(*_HELDOUT_ELEVATION_DEG))
        tint = np.zeros(3)
        tint[int(rng.integers(3))] = rng.uniform(*_HELDOUT_TINT)  # a coloured cast
        ambient = rng.uniform(0.05, 0.12)
    azim = rng.uniform(0, 2 * np.pi)
    direction = (
        float(-np.cos(elev) * np.cos(azim)),
        float(-np.cos(elev) * np.sin(azim)),
        float(-np.sin(elev)),
    )
    color = tuple(float(c) for c in 1.0 - tint)
    return Illumination(float(intensity), direction, color, float(ambient))  # type: ignore[arg-type]


def apply_appearance(model: mujoco.MjModel, rng: np.random.Generator, scale: float = 0.06) -> None:
    """Small random perturbations of every object's and the table's colour."""
    for g in range(model.ngeom):
        if model.geom_matid[g] >= 0:
            mat = model.geom_matid[g]
            model.mat_rgba[mat, :3] = np.clip(
                model.mat_rgba[mat, :3] + rng.uniform(-scale, scale, 3), 0, 1
            )
        else:
            model.geom_rgba[g, :3] = np.clip(
                model.geom_rgba[g, :3] + rng.uniform(-scale, scale, 3), 0, 1
            )


@dataclass(frozen=True)
class Push:
    """An external horizontal force on the wrist (Fig. 4's physical perturbation)."""

    force: float = 20.0
    duration: float = 0.2
    body: str = "wrist_3_link"

    def wrench(self, rng: np.random.Generator) -> np.ndarray:
        """A (6,) force/torque with a random horizontal direction."""
        angle = rng.uniform(0, 2 * np.pi)
        return np.array([np.cos(angle), np.sin(angle), 0.0, 0.0, 0.0, 0.0]) * self.force

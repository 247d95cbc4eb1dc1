"""Project-wide constants: control rate, episode step limits, image size, DOF layout, object
vocabulary, seed ranges."""

from __future__ import annotations

from typing import Final

# --- control -----------------------------------------------------------------
CONTROL_HZ: Final[int] = 20
"""Policy / expert control rate (the paper's simulator ran at 20 Hz)."""
CONTROL_DT: Final[float] = 1.0 / CONTROL_HZ
N_JOINTS: Final[int] = 6
"""Arm joints (UR5e layout)."""
N_DOF: Final[int] = 7
"""State and action layout: 6 joint angles (rad) + gripper command g in [0, 1]."""
GRIPPER_CLOSE_THRESHOLD: Final[float] = 0.5
"""g > 0.5 closes the fingers."""

# --- episode step limits (control steps at CONTROL_HZ) -------------------------
MAX_PICK_STEPS: Final[int] = 250
"""The pick sub-task's step limit where a policy's checkpoint records none (a checkpoint
records 1.5x its training data's longest pick demonstration)."""
MAX_POUR_STEPS: Final[int] = 320
"""...and the pour's."""
PICK_JUDGE_STEPS: Final[int] = 20
"""Pick success is judged over the 1 s after the pick sub-task ends (the last target held)."""
POUR_SETTLE_STEPS: Final[int] = 10
"""After the pour, particles in flight get 0.5 s to land before they are counted."""

# --- camera ------------------------------------------------------------------
IMAGE_WIDTH: Final[int] = 569
IMAGE_HEIGHT: Final[int] = 320

# --- object vocabulary (the paper's 3 cups and 20 bowls) ---------------------
CUP_COLORS: Final[tuple[str, ...]] = ("red", "green", "blue")
BOWL_COLORS: Final[tuple[str, ...]] = ("red", "green", "blue", "yellow", "pink")
BOWL_SIZES: Final[tuple[str, ...]] = ("large", "small")
BOWL_SHAPES: Final[tuple[str, ...]] = ("round", "square")
QUANTITIES: Final[tuple[str, ...]] = ("some", "all")

# --- seeds -------------------------------------------------------------------
TEST_SEED_START: Final[int] = 1_000_000
"""Seeds >= this are test seeds: no training, validation or detector data comes from them."""
VALIDATION_SEED_START: Final[int] = 900_000
"""Seeds in [VALIDATION_SEED_START, TEST_SEED_START) are validation; below are training."""
MAX_SEED: Final[int] = 2**32 - 1

"""Seed validation and the one place where seeds are split into train / validation / test."""

from __future__ import annotations

from typing import Literal

import numpy as np

from langpolicy.constants import MAX_SEED, TEST_SEED_START, VALIDATION_SEED_START
from langpolicy.errors import InvalidInputError

Split = Literal["train", "validation", "test"]
SPLIT_RANGES: dict[str, tuple[int, int]] = {
    "train": (0, VALIDATION_SEED_START),
    "validation": (VALIDATION_SEED_START, TEST_SEED_START),
    "test": (TEST_SEED_START, MAX_SEED + 1),
}
"""Half-open seed ranges per split; training data never comes from test seeds."""


def validate_seed(seed: object) -> int:
    """Return `seed` as an int, or raise naming what was wrong and what is allowed."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise InvalidInputError(
            f"seed must be an integer in [0, {MAX_SEED}], got {seed!r} ({type(seed).__name__})"
        )
    value = int(seed)
    if not 0 <= value <= MAX_SEED:
        raise InvalidInputError(f"seed must be an integer in [0, {MAX_SEED}], got {value}")
    return value


def split_of(seed: int) -> Split:
    """Which split a seed belongs to."""
    value = validate_seed(seed)
    if value >= TEST_SEED_START:
        return "test"
    if value >= VALIDATION_SEED_START:
        return "validation"
    return "train"


def stream(seed: int, purpose: int) -> np.random.Generator:
    """An independent random stream of `seed` (0 layout, 1 task, 2 variation, 3 expert...)."""
    return np.random.default_rng([validate_seed(seed), purpose])

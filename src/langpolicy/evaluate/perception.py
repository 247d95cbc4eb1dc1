"""The perception an evaluation runs with: the detector (default) or the simulator's oracle."""

from __future__ import annotations

from pathlib import Path
from typing import Final

import numpy as np

from langpolicy.errors import InvalidInputError, LangPolicyError, unknown
from langpolicy.evaluate.runner import Perception

PERCEPTIONS: Final[tuple[str, ...]] = ("detector", "oracle")


def make_perception(
    name: str, rng: np.random.Generator, detector_path: str | Path | None = None
) -> Perception:
    """A Perception by name; `rng` draws the slot order, `detector_path` None is the shipped
    detector. The detector is imported only when asked for."""
    if name not in PERCEPTIONS:
        raise unknown("perception", name, PERCEPTIONS)
    if name == "oracle":
        if detector_path is not None:
            raise InvalidInputError(
                f"--detector {detector_path} was given with perception 'oracle'; "
                "use --perception detector"
            )
        from langpolicy.perception.oracle import OraclePerception

        return OraclePerception(rng)
    try:
        from langpolicy.perception.detector import DetectorPerception
    except ImportError as err:
        raise InvalidInputError(
            f"the detector is not available ({err}); use --perception oracle"
        ) from None
    try:
        perception: Perception = DetectorPerception.load(detector_path, rng)
    except LangPolicyError as err:
        raise InvalidInputError(f"{err}; pass --detector PATH or use --perception oracle") from err
    return perception

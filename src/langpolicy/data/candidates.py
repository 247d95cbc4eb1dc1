"""Candidate features F (6, 5) = [class value, x0, y0, x1, y1] per slot, in a seeded order."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from langpolicy.data.schema import CANDIDATE_DIM, MAX_CANDIDATES
from langpolicy.errors import InvalidInputError
from langpolicy.sim.objects import OBJECT_CLASSES, object_class


@dataclass(frozen=True)
class CandidateSlots:
    """The candidates of one image laid out in slots."""

    features: np.ndarray  # (6, 5) float32: class value, x0, y0, x1, y1; zeros in padding
    mask: np.ndarray  # (6,) bool: True where a slot holds a candidate
    label: int  # slot of the target, -1 when the target is not among the candidates
    ids: tuple[str, ...]  # (6,) object id per slot, "" in padding


def class_value_of(class_index: int) -> float:
    """The class index scaled to [0, 1] (ObjectClass.class_value)."""
    return class_index / (len(OBJECT_CLASSES) - 1)


def candidate_slots(
    ids: Sequence[str],
    class_indices: Sequence[int],
    boxes: Sequence[Sequence[float]],
    target_id: str,
    rng: np.random.Generator | None,
) -> CandidateSlots:
    """Place k <= 6 candidates in the first k slots in a random order drawn from `rng`.

    With `rng` None the given order is kept. The order hides which object is the target:
    otherwise the slot alone (e.g. scene order, cups first) would give it away.
    """
    k = len(ids)
    if not k == len(class_indices) == len(boxes):
        raise InvalidInputError(
            f"ids, class_indices and boxes must have one entry per candidate, got "
            f"{k}, {len(class_indices)}, {len(boxes)}"
        )
    if k > MAX_CANDIDATES:
        raise InvalidInputError(f"at most {MAX_CANDIDATES} candidates, got {k}")
    order = rng.permutation(k) if rng is not None else np.arange(k)
    features = np.zeros((MAX_CANDIDATES, CANDIDATE_DIM), dtype=np.float32)
    mask = np.zeros(MAX_CANDIDATES, dtype=bool)
    slot_ids = [""] * MAX_CANDIDATES
    label = -1
    for slot, j in enumerate(order.tolist()):
        features[slot, 0] = class_value_of(int(class_indices[j]))
        features[slot, 1:] = np.asarray(boxes[j], dtype=np.float32)
        mask[slot] = True
        slot_ids[slot] = ids[j]
        if ids[j] == target_id:
            label = slot
    return CandidateSlots(features, mask, label, tuple(slot_ids))


def slots_from_ground_truth(
    objects: Sequence[Mapping[str, Any]], target_id: str, rng: np.random.Generator | None
) -> CandidateSlots:
    """Candidate slots from ``env.ground_truth()`` dicts: the objects with a box (visible)."""
    visible = [o for o in objects if o.get("bbox") is not None]
    return candidate_slots(
        [str(o["id"]) for o in visible],
        [object_class(str(o["id"])).index for o in visible],
        [list(o["bbox"]) for o in visible],
        target_id,
        rng,
    )

"""Detections: class, normalized box and score; IoU, non-maximum suppression, matching."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment

from langpolicy.sim.objects import OBJECT_CLASSES

MATCH_IOU: float = 0.5
"""A detection and an object match at IoU >= 0.5 (the issue's, and PASCAL's, threshold)."""


@dataclass(frozen=True)
class Detection:
    """One detected object: class index (into OBJECT_CLASSES), box [x0, y0, x1, y1] normalized
    to the image, and confidence in [0, 1]."""

    class_index: int
    bbox: tuple[float, float, float, float]
    score: float

    @property
    def class_id(self) -> str:
        """The class named as the scene's object ids, e.g. ``bowl-small-square-green``."""
        return OBJECT_CLASSES[self.class_index].id

    def to_json(self) -> dict[str, Any]:
        return {
            "class": self.class_id,
            "bbox": [round(float(v), 4) for v in self.bbox],
            "score": round(float(self.score), 4),
        }


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of every box in `a` (N, 4) with every box in `b` (M, 4) -> (N, M)."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    x0 = np.maximum(a[:, None, 0], b[None, :, 0])
    y0 = np.maximum(a[:, None, 1], b[None, :, 1])
    x1 = np.minimum(a[:, None, 2], b[None, :, 2])
    y1 = np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(x1 - x0, 0, None) * np.clip(y1 - y0, 0, None)
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    union = area_a[:, None] + area_b[None, :] - inter
    out: np.ndarray = np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)
    return out


def non_max_suppression(dets: Sequence[Detection], iou: float = 0.5) -> list[Detection]:
    """Class-agnostic NMS: keep the highest-scoring box of any group overlapping at > `iou`.

    Class-agnostic because two objects never stand in the same place on the table: two boxes
    on one spot are one object seen as two classes, and only the surer one is kept.
    """
    order = sorted(dets, key=lambda d: -d.score)
    kept: list[Detection] = []
    for d in order:
        if not kept or box_iou(np.array([d.bbox]), np.array([k.bbox for k in kept])).max() <= iou:
            kept.append(d)
    return kept


def match_detections(
    boxes: Sequence[Sequence[float]] | np.ndarray,
    gt_boxes: Sequence[Sequence[float]] | np.ndarray,
    min_iou: float = MATCH_IOU,
) -> list[int | None]:
    """For each detected box the index of the ground-truth box it matches (None if none).

    One-to-one (Hungarian matching on IoU); a pair below `min_iou` is no match.
    """
    n, m = len(boxes), len(gt_boxes)
    if n == 0 or m == 0:
        return [None] * n
    iou = box_iou(np.asarray(boxes), np.asarray(gt_boxes))
    rows, cols = linear_sum_assignment(-iou)
    out: list[int | None] = [None] * n
    for r, c in zip(rows.tolist(), cols.tolist(), strict=True):
        if iou[r, c] >= min_iou:
            out[r] = c
    return out

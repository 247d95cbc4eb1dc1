"""Detection quality: per-image detection rate, per-object precision and recall."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from langpolicy.perception.detection import Detection, match_detections


@dataclass(frozen=True)
class ImageScore:
    true_positives: int
    false_positives: int
    false_negatives: int

    @property
    def correct(self) -> bool:
        """Every object found with the right class at IoU >= 0.5, and no extra candidate."""
        return self.false_positives == 0 and self.false_negatives == 0


def score_image(
    dets: Sequence[Detection], gt_boxes: np.ndarray, gt_classes: np.ndarray
) -> ImageScore:
    """Score one image against its K objects: boxes (K, 4), classes (K,).

    A detection is a true positive when it matches an object (one-to-one, IoU >= 0.5) and
    names its class; any other detection is a false positive, any object without a true
    positive a false negative.
    """
    match = match_detections([d.bbox for d in dets], np.asarray(gt_boxes).reshape(-1, 4))
    tp = sum(
        m is not None and d.class_index == int(gt_classes[m])
        for d, m in zip(dets, match, strict=True)
    )
    return ImageScore(tp, len(dets) - tp, len(gt_classes) - tp)


@dataclass(frozen=True)
class DetectionScores:
    n_images: int
    detection_rate: float
    precision: float
    recall: float

    def to_dict(self) -> dict[str, float | int]:
        return {
            "n_images": self.n_images,
            "detection_rate": self.detection_rate,
            "precision": self.precision,
            "recall": self.recall,
        }


def summarize_scores(scores: Sequence[ImageScore]) -> DetectionScores:
    tp = sum(s.true_positives for s in scores)
    fp = sum(s.false_positives for s in scores)
    fn = sum(s.false_negatives for s in scores)
    n = len(scores)
    return DetectionScores(
        n,
        sum(s.correct for s in scores) / n if n else 0.0,
        tp / (tp + fp) if tp + fp else 1.0,
        tp / (tp + fn) if tp + fn else 1.0,
    )

"""Per-image detection rate and per-object precision / recall."""

from __future__ import annotations

import numpy as np
import pytest

from langpolicy.perception.detection import Detection
from langpolicy.perception.scoring import score_image, summarize_scores

GT = np.array([[0.1, 0.1, 0.2, 0.2], [0.5, 0.5, 0.6, 0.6]])
CLASSES = np.array([3, 8])


def test_an_image_is_correct_only_with_every_object_right_and_nothing_extra() -> None:
    right = [Detection(3, (0.1, 0.1, 0.2, 0.2), 0.9), Detection(8, (0.5, 0.5, 0.6, 0.6), 0.8)]
    wrong_class = [right[0], Detection(9, (0.5, 0.5, 0.6, 0.6), 0.8)]
    extra = [*right, Detection(1, (0.8, 0.8, 0.9, 0.9), 0.6)]
    missed = right[:1]
    scores = [score_image(d, GT, CLASSES) for d in (right, wrong_class, extra, missed)]
    assert [s.correct for s in scores] == [True, False, False, False]
    assert (scores[1].true_positives, scores[1].false_positives, scores[1].false_negatives) == (
        1,
        1,
        1,
    )
    total = summarize_scores(scores)
    assert total.detection_rate == 0.25
    assert total.precision == pytest.approx(6 / 8)
    assert total.recall == pytest.approx(6 / 8)

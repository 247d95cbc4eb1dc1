"""IoU, non-maximum suppression and Hungarian matching of detections to objects."""

from __future__ import annotations

import numpy as np
import pytest

from langpolicy.perception.detection import (
    Detection,
    box_iou,
    match_detections,
    non_max_suppression,
)


def test_box_iou_of_known_boxes() -> None:
    a = np.array([[0.0, 0.0, 0.2, 0.2]])
    b = np.array([[0.0, 0.0, 0.2, 0.2], [0.1, 0.0, 0.3, 0.2], [0.5, 0.5, 0.6, 0.6]])
    assert box_iou(a, b)[0] == pytest.approx([1.0, 1 / 3, 0.0])


def test_nms_keeps_the_surer_of_two_boxes_on_one_spot_whatever_their_class() -> None:
    dets = [
        Detection(3, (0.1, 0.1, 0.2, 0.2), 0.7),
        Detection(5, (0.1, 0.1, 0.2, 0.21), 0.9),
        Detection(3, (0.5, 0.5, 0.6, 0.6), 0.6),
    ]
    kept = non_max_suppression(dets, 0.5)
    assert [d.score for d in kept] == [0.9, 0.6]
    assert kept[0].class_index == 5


def test_matching_is_one_to_one_and_drops_pairs_below_half_iou() -> None:
    gt = [[0.0, 0.0, 0.2, 0.2], [0.5, 0.5, 0.7, 0.7]]
    dets = [[0.51, 0.5, 0.7, 0.7], [0.0, 0.0, 0.2, 0.19], [0.01, 0.0, 0.2, 0.2], [0.9, 0.9, 1, 1]]
    match = match_detections(dets, gt)
    assert match[0] == 1
    assert sorted(m for m in match[1:3] if m is not None) == [0]  # one of the two, not both
    assert match[3] is None
    assert match_detections([], gt) == []
    assert match_detections(dets[:1], []) == [None]


def test_detection_json_names_the_class_like_the_scene_ids() -> None:
    d = Detection(0, (0.1, 0.2, 0.3, 0.4), 0.987654)
    assert d.to_json() == {"class": "cup-red", "bbox": [0.1, 0.2, 0.3, 0.4], "score": 0.9877}

"""IoU, non-maximum suppression and Hungarian matching of detections to objects."""

from __future__ import annotations

import numpy as np
import pytest

from langpolicy.perception.detection import (
    MATCH_IOU,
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


def _strip(x0: float, x1: float) -> list[float]:
    """A box over x0..x1, y 0..0.5: IoUs of such boxes are ratios of lengths."""
    return [x0, 0.0, x1, 0.5]


@pytest.mark.parametrize(
    ("x1", "matched"), [(0.25, True), (0.2499, False), (0.2501, True), (0.5, True)]
)
def test_matching_at_iou_one_half_on_both_sides(x1: float, matched: bool) -> None:
    gt = [[0.0, 0.0, 0.5, 1.0]]
    det = [[0.0, 0.0, x1, 1.0]]  # inside the object: IoU = x1 / 0.5
    assert float(box_iou(np.array(det), np.array(gt))[0, 0]) == pytest.approx(x1 / 0.5)
    assert match_detections(det, gt) == ([0] if matched else [None])
    assert MATCH_IOU == 0.5  # the PASCAL threshold the README gives


def test_the_threshold_argument_is_used_on_both_sides() -> None:
    gt, det = [_strip(0.0, 0.5)], [_strip(0.0, 0.3)]  # IoU 0.6
    assert match_detections(det, gt, min_iou=0.6) == [0]
    assert match_detections(det, gt, min_iou=0.61) == [None]


def test_hungarian_matching_finds_two_pairs_where_greedy_finds_one() -> None:
    gt = [_strip(0.0, 0.5), _strip(0.25, 0.75)]
    dets = [_strip(0.0, 0.3), _strip(0.0, 0.7)]
    # by hand: A-gt0 0.3/0.5 = 0.6, A-gt1 0.05/0.75, B-gt0 0.5/0.7, B-gt1 0.45/0.75 = 0.6
    want = np.array([[0.6, 0.05 / 0.75], [0.5 / 0.7, 0.6]])
    assert box_iou(np.array(dets), np.array(gt)) == pytest.approx(want)
    # greedy would give B the best pair (gt0, 5/7) and leave A without one above 0.5
    assert match_detections(dets, gt) == [0, 1]
    assert match_detections(dets[::-1], gt) == [1, 0]


@pytest.mark.parametrize(("x1", "both_kept"), [(0.25, True), (0.2501, False)])
def test_nms_keeps_boxes_overlapping_at_exactly_the_threshold(x1: float, both_kept: bool) -> None:
    dets = [Detection(1, (0.0, 0.0, 0.5, 1.0), 0.9), Detection(2, (0.0, 0.0, x1, 1.0), 0.8)]
    kept = non_max_suppression(dets, 0.5)
    assert [d.class_index for d in kept] == ([1, 2] if both_kept else [1])


def test_iou_of_disjoint_touching_and_degenerate_boxes() -> None:
    a = np.array([[0.0, 0.0, 0.2, 0.2]])
    b = np.array([[0.2, 0.0, 0.4, 0.2], [0.1, 0.1, 0.1, 0.1], [0.05, 0.05, 0.15, 0.15]])
    assert box_iou(a, b)[0] == pytest.approx([0.0, 0.0, 0.25])
    assert box_iou(b[1:2], b[1:2])[0, 0] == 0.0  # zero area: no union to divide by


def test_iou_of_boxes_apart_along_one_axis_or_both_is_zero() -> None:
    a = np.array([[0.0, 0.0, 0.2, 0.2]])
    apart = np.array(
        [
            [0.3, 0.0, 0.5, 0.2],  # apart in x, level in y
            [0.0, 0.3, 0.2, 0.5],  # apart in y
            [0.3, 0.3, 0.5, 0.5],  # apart in both (negative overlaps multiply to > 0)
        ]
    )
    assert box_iou(a, apart)[0].tolist() == [0.0, 0.0, 0.0]
    assert box_iou(apart, a)[:, 0].tolist() == [0.0, 0.0, 0.0]


def test_nms_suppresses_at_more_than_one_half_by_default() -> None:
    dets = [Detection(1, (0.0, 0.0, 0.5, 1.0), 0.9), Detection(2, (0.0, 0.0, 0.3, 1.0), 0.8)]
    assert [d.class_index for d in non_max_suppression(dets)] == [1]  # IoU 0.6
    wide = [Detection(1, (0.0, 0.0, 0.5, 1.0), 0.9), Detection(2, (0.0, 0.0, 0.2, 1.0), 0.8)]
    assert len(non_max_suppression(wide)) == 2  # IoU 0.4


def test_detection_json_rounds_to_four_decimals() -> None:
    d = Detection(4, (0.123456, 0.5, 0.654321, 0.99999), 0.333333)
    assert d.to_json() == {
        "class": d.class_id, "bbox": [0.1235, 0.5, 0.6543, 1.0], "score": 0.3333,
    }  # fmt: skip

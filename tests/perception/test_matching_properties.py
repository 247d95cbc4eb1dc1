"""Matching detections to objects: rules that hold for every set of boxes (hypothesis)."""

from __future__ import annotations

from hypothesis import assume, given, settings
from hypothesis import strategies as st

from langpolicy.perception.detection import match_detections

PROPERTY = settings(max_examples=80, deadline=None, derandomize=True, database=None)


@st.composite
def boxes(draw: st.DrawFn, max_size: int = 5) -> list[list[float]]:
    """Boxes on a 1/40 grid (so that IoUs are exact ratios), none degenerate."""
    out = []
    for _ in range(draw(st.integers(0, max_size))):
        x0, y0 = draw(st.integers(0, 30)), draw(st.integers(0, 30))
        w, h = draw(st.integers(2, 10)), draw(st.integers(2, 10))
        out.append([x0 / 40, y0 / 40, (x0 + w) / 40, (y0 + h) / 40])
    return out


def _iou(a: list[float], b: list[float]) -> float:
    """IoU written out for one pair (independent of box_iou)."""
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    inter = max(w, 0.0) * max(h, 0.0)
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def _pairs(dets: list[list[float]], gts: list[list[float]]) -> set[tuple[tuple, tuple]]:
    match = match_detections(dets, gts)
    return {(tuple(dets[i]), tuple(gts[j])) for i, j in enumerate(match) if j is not None}


def _distinct_ious(dets: list[list[float]], gts: list[list[float]]) -> bool:
    values = [round(_iou(d, g), 12) for d in dets for g in gts]
    values = [v for v in values if v > 0]
    return len(values) == len(set(values))


@PROPERTY
@given(boxes(), boxes(), st.randoms(use_true_random=False))
def test_matching_does_not_depend_on_the_order_of_the_boxes(
    dets: list[list[float]], gts: list[list[float]], rnd: object
) -> None:
    assume(_distinct_ious(dets, gts))  # no ties, so the optimal assignment is unique
    want = _pairs(dets, gts)
    shuffled_dets, shuffled_gts = list(dets), list(gts)
    rnd.shuffle(shuffled_dets)  # type: ignore[attr-defined]
    rnd.shuffle(shuffled_gts)  # type: ignore[attr-defined]
    assert _pairs(shuffled_dets, gts) == want
    assert _pairs(dets, shuffled_gts) == want
    assert _pairs(shuffled_dets, shuffled_gts) == want


@PROPERTY
@given(boxes(), boxes())
def test_matches_are_one_to_one_and_at_least_half_iou(
    dets: list[list[float]], gts: list[list[float]]
) -> None:
    match = match_detections(dets, gts)
    assert len(match) == len(dets)
    taken = [j for j in match if j is not None]
    assert len(taken) == len(set(taken))
    for i, j in enumerate(match):
        if j is not None:
            assert _iou(dets[i], gts[j]) >= 0.5 - 1e-12
    if len(dets) == 1 and gts:  # one detection: its best object, if that reaches 0.5
        best = max(range(len(gts)), key=lambda k: _iou(dets[0], gts[k]))
        assert match == ([best] if _iou(dets[0], gts[best]) >= 0.5 else [None]) or (
            match[0] is not None and _iou(dets[0], gts[match[0]]) == _iou(dets[0], gts[best])
        )

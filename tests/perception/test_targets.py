"""Centre-point targets decode back to the boxes and classes they were made from."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from langpolicy.errors import InvalidInputError
from langpolicy.perception.network import CLS, HEAT, N_OUT, OFFSET, SIZE
from langpolicy.perception.targets import (
    DecodeConfig,
    Targets,
    decode,
    detection_loss,
    encode_targets,
)

GRID = (40, 71)


def _perfect_output(t: Targets, peak: np.ndarray | None = None) -> torch.Tensor:
    """The raw output a perfect network would give for targets `t`."""
    hg, wg = t.heat.shape
    out = torch.full((1, N_OUT, hg, wg), 0.0)
    heat = np.clip(t.heat * (peak if peak is not None else 1.0), 1e-4, 1 - 1e-4)
    out[0, HEAT.start] = torch.logit(torch.from_numpy(heat.astype(np.float32)))
    onehot = torch.zeros(CLS.stop - CLS.start, hg, wg)
    cls = torch.from_numpy(t.cls)
    onehot[cls.clamp(min=0), torch.arange(hg)[:, None], torch.arange(wg)[None]] = 20.0
    out[0, CLS] = onehot * (cls >= 0)
    out[0, SIZE] = torch.from_numpy(t.size)
    out[0, OFFSET] = torch.from_numpy(t.offset)
    return out


def test_decoding_recovers_boxes_and_classes_of_a_synthetic_case() -> None:
    boxes = np.array([[0.1, 0.5, 0.15, 0.6], [0.4, 0.4, 0.52, 0.62], [0.8, 0.7, 0.9, 0.9]])
    classes = np.array([0, 7, 22])
    dets = decode(_perfect_output(encode_targets(boxes, classes, GRID)))[0]
    assert sorted(d.class_index for d in dets) == [0, 7, 22]
    for d in dets:
        k = list(classes).index(d.class_index)
        assert d.bbox == pytest.approx(tuple(boxes[k]), abs=1e-4)
        assert d.score > 0.99


def test_candidates_come_ordered_by_confidence_and_capped_at_six() -> None:
    n = 8
    boxes = np.array([[0.1 * i + 0.01, 0.51, 0.1 * i + 0.06, 0.6] for i in range(n)])
    classes = np.arange(n)
    t = encode_targets(boxes, classes, GRID, positive_radius=0.0)  # one peak cell per object
    # Peak confidence rises with the object's index: 0.6 .. 0.95.
    peak = np.ones(GRID)
    for i, b in enumerate(boxes):
        cy, cx = int((b[1] + b[3]) / 2 * GRID[0]), int((b[0] + b[2]) / 2 * GRID[1])
        peak[cy, cx] = 0.6 + 0.05 * i
    dets = decode(_perfect_output(t, peak), DecodeConfig())[0]
    assert len(dets) == 6
    scores = [d.score for d in dets]
    assert scores == sorted(scores, reverse=True)
    assert [d.class_index for d in dets] == [7, 6, 5, 4, 3, 2]


def test_targets_put_exact_peaks_at_centres_and_learn_class_around_them() -> None:
    t = encode_targets(np.array([[0.2, 0.2, 0.3, 0.4]]), np.array([4]), GRID, 0.0)
    assert t.heat.max() == 1.0 and (t.heat == 1.0).sum() == 1
    i, j = np.argwhere(t.heat == 1.0)[0]
    assert (i, j) == (int(0.3 * GRID[0]), int(0.25 * GRID[1]))  # the cell holding the centre
    assert t.cls[i, j] == 4 and (t.cls == 4).sum() > 1
    assert t.size[:, i, j] == pytest.approx([0.1 * GRID[1], 0.2 * GRID[0]])


def _box_centred_at(cx: float, cy: float, w: float = 2.6, h: float = 3.8) -> np.ndarray:
    """A cup-sized box (w x h cells) centred at grid coordinates (cx, cy), normalized."""
    hg, wg = GRID
    return np.array([[(cx - w / 2) / wg, (cy - h / 2) / hg, (cx + w / 2) / wg, (cy + h / 2) / hg]])


@pytest.mark.parametrize(
    ("cx", "cy", "n_positive"),
    [(20.5, 10.5, 1), (20.1, 10.5, 2), (20.5, 10.9, 2), (20.02, 11.97, 4)],
)
def test_positives_are_the_cells_within_the_radius_of_the_centre(
    cx: float, cy: float, n_positive: int
) -> None:
    # A centre at a cell's centre has one positive; near a border 2, near a corner 4: the
    # cells the network cannot tell apart are all positives, so it need not hedge.
    t = encode_targets(_box_centred_at(cx, cy), np.array([1]), GRID)
    positive = np.argwhere(t.heat == 1.0)
    assert len(positive) == n_positive
    assert [int(cy), int(cx)] in positive.tolist()
    for i, j in positive:
        assert abs(j + 0.5 - cx) < 0.75 and abs(i + 0.5 - cy) < 0.75
        assert t.cls[i, j] == 1  # every positive learns the class, size and offset
        decoded = (j + t.offset[0, i, j], i + t.offset[1, i, j])
        assert decoded == pytest.approx((cx, cy), abs=1e-4)


def test_a_positive_radius_outside_its_range_is_refused() -> None:
    with pytest.raises(InvalidInputError, match="positive_radius"):
        encode_targets(_box_centred_at(20.5, 10.5), np.array([1]), GRID, 1.5)


def test_loss_is_lower_for_the_perfect_output_than_for_a_blank_one() -> None:
    t = encode_targets(np.array([[0.2, 0.2, 0.3, 0.4]]), np.array([4]), GRID)
    args = [torch.from_numpy(a)[None] for a in (t.heat, t.cls, t.size, t.offset)]
    good, _ = detection_loss(_perfect_output(t), *args)
    blank, info = detection_loss(torch.zeros(1, N_OUT, *GRID), *args)
    assert float(good) < 0.1 * float(blank)
    assert set(info) == {"heat", "class", "size", "offset"}

"""Centre-point training targets from ground-truth boxes, the detection loss, and decoding."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from langpolicy.errors import InvalidInputError
from langpolicy.perception.detection import Detection, non_max_suppression
from langpolicy.perception.network import CLS, HEAT, OFFSET, SIZE

CLASS_REGION: float = 0.3
"""Cells whose Gaussian for an object exceeds this learn its class, size and offset too: the
decoded peak may land a cell off the true centre."""
POSITIVE_RADIUS: float = 0.75
"""A cell is a heatmap positive (target 1) when its centre lies within this many cells of the
object's centre along both axes, besides the cell that holds the centre. With that cell alone
(radius 0), a centre near a cell border or corner makes the 2 or 4 cells around it equally
likely positives to the network, which then hedges at a peak near 0.5 on a plainly visible
object; within 0.75, the nearest cell is always a positive by a margin of a quarter cell."""
SIZE_WEIGHT: float = 0.2
OFFSET_WEIGHT: float = 1.0
CLASS_WEIGHT: float = 1.0


@dataclass(frozen=True)
class Targets:
    """Per-image targets on the (Hg, Wg) output grid."""

    heat: np.ndarray  # (Hg, Wg) float32 in [0, 1]; exactly 1 at object centres
    cls: np.ndarray  # (Hg, Wg) int64 class index, -1 where no class is learned
    size: np.ndarray  # (2, Hg, Wg) float32 box width, height in grid cells
    offset: np.ndarray  # (2, Hg, Wg) float32 centre minus cell corner, in cells


def check_positive_radius(value: float) -> None:
    """An error naming the valid range unless `value` is a valid positive radius (cells)."""
    if not 0.0 <= value < 1.5:
        raise InvalidInputError(f"positive_radius must be in [0, 1.5) cells, got {value}")


def encode_targets(
    boxes: np.ndarray,
    classes: np.ndarray,
    grid: tuple[int, int],
    positive_radius: float = POSITIVE_RADIUS,
) -> Targets:
    """Targets of one image from its K boxes (K, 4) normalized and classes (K,);
    `positive_radius` as POSITIVE_RADIUS (0: the centre's cell alone, as CenterNet)."""
    check_positive_radius(positive_radius)
    hg, wg = grid
    heat = np.zeros((hg, wg), dtype=np.float32)
    best = np.zeros((hg, wg), dtype=np.float32)  # the Gaussian that owns each cell
    cls = np.full((hg, wg), -1, dtype=np.int64)
    size = np.zeros((2, hg, wg), dtype=np.float32)
    offset = np.zeros((2, hg, wg), dtype=np.float32)
    ys, xs = np.mgrid[0:hg, 0:wg].astype(np.float32)
    for box, c in zip(np.asarray(boxes, np.float32), np.asarray(classes), strict=True):
        x0, y0, x1, y1 = box
        w, h = (x1 - x0) * wg, (y1 - y0) * hg
        cx, cy = (x0 + x1) / 2 * wg, (y0 + y1) / 2 * hg
        i, j = min(int(cy), hg - 1), min(int(cx), wg - 1)
        # A cell's value is the Gaussian at its centre; sigma grows with the box (CenterNet).
        sx, sy = max(0.5, w / 6), max(0.5, h / 6)
        g = np.exp(-((xs + 0.5 - cx) ** 2 / (2 * sx**2) + (ys + 0.5 - cy) ** 2 / (2 * sy**2)))
        g[i, j] = 1.0
        near = (np.abs(xs + 0.5 - cx) < positive_radius) & (np.abs(ys + 0.5 - cy) < positive_radius)
        g[near] = 1.0
        heat = np.maximum(heat, g)
        own = (g > CLASS_REGION) & (g > best)
        best = np.where(own, g, best)
        cls[own] = int(c)
        size[0][own], size[1][own] = w, h
        offset[0][own] = cx - xs[own]
        offset[1][own] = cy - ys[own]
    return Targets(heat, cls, size, offset)


def detection_loss(
    out: torch.Tensor,
    heat: torch.Tensor,
    cls: torch.Tensor,
    size: torch.Tensor,
    offset: torch.Tensor,
) -> tuple[torch.Tensor, dict[str, float]]:
    """Focal loss on the heatmap + class cross-entropy + L1 on size and offset.

    out (B, N_OUT, Hg, Wg); heat (B, Hg, Wg); cls (B, Hg, Wg) with -1 ignored; size and
    offset (B, 2, Hg, Wg), learned where cls >= 0.
    """
    logit = out[:, HEAT].squeeze(1)  # (B, Hg, Wg)
    p = torch.sigmoid(logit).clamp(1e-4, 1 - 1e-4)
    pos = heat >= 1.0
    n_pos = pos.sum().clamp(min=1)
    # CenterNet's penalty-reduced focal loss (alpha 2, beta 4).
    pos_loss = -((1 - p) ** 2 * torch.log(p))[pos].sum()
    neg_loss = -(((1 - heat) ** 4) * p**2 * torch.log(1 - p))[~pos].sum()
    heat_loss = (pos_loss + neg_loss) / n_pos
    region = cls >= 0  # (B, Hg, Wg)
    n_region = region.sum().clamp(min=1)
    cls_loss = F.cross_entropy(out[:, CLS], cls, ignore_index=-1, reduction="sum") / n_region
    m = region.unsqueeze(1).float()  # (B, 1, Hg, Wg)
    size_loss = ((out[:, SIZE] - size).abs() * m).sum() / n_region
    offset_loss = ((out[:, OFFSET] - offset).abs() * m).sum() / n_region
    loss = (
        heat_loss + CLASS_WEIGHT * cls_loss + SIZE_WEIGHT * size_loss + OFFSET_WEIGHT * offset_loss
    )
    info = {
        "heat": float(heat_loss.detach()),
        "class": float(cls_loss.detach()),
        "size": float(size_loss.detach()),
        "offset": float(offset_loss.detach()),
    }
    return loss, info


@dataclass(frozen=True)
class DecodeConfig:
    """How raw outputs become candidates."""

    score_threshold: float = 0.5
    nms_iou: float = 0.5
    max_candidates: int = 6
    max_peaks: int = 20


def decode(out: torch.Tensor, cfg: DecodeConfig | None = None) -> list[list[Detection]]:
    """Raw outputs (B, N_OUT, Hg, Wg) -> per image the detections, best first, at most
    `max_candidates`; score = heatmap peak x class probability."""
    cfg = cfg or DecodeConfig()
    b, _, hg, wg = out.shape
    heat = torch.sigmoid(out[:, HEAT])  # (B, 1, Hg, Wg)
    peaks = heat == F.max_pool2d(heat, 3, stride=1, padding=1)
    heat = (heat * peaks).view(b, -1)
    probs = torch.softmax(out[:, CLS], dim=1)  # (B, C, Hg, Wg)
    k = min(cfg.max_peaks, hg * wg)
    top, index = heat.topk(k, dim=1)  # (B, k)
    result: list[list[Detection]] = []
    for n in range(b):
        dets: list[Detection] = []
        for value, flat in zip(top[n].tolist(), index[n].tolist(), strict=True):
            if value < cfg.score_threshold:
                break
            i, j = divmod(flat, wg)
            p, c = probs[n, :, i, j].max(dim=0)
            score = value * float(p)
            if score < cfg.score_threshold:
                continue
            cx = (j + float(out[n, OFFSET.start, i, j])) / wg
            cy = (i + float(out[n, OFFSET.start + 1, i, j])) / hg
            w = max(float(out[n, SIZE.start, i, j]), 0.0) / wg
            h = max(float(out[n, SIZE.start + 1, i, j]), 0.0) / hg
            box = (
                float(np.clip(cx - w / 2, 0, 1)),
                float(np.clip(cy - h / 2, 0, 1)),
                float(np.clip(cx + w / 2, 0, 1)),
                float(np.clip(cy + h / 2, 0, 1)),
            )
            dets.append(Detection(int(c), box, score))
        result.append(non_max_suppression(dets, cfg.nms_iou)[: cfg.max_candidates])
    return result

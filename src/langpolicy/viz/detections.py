"""An image with its detections drawn on: box, class and score per candidate."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from PIL import Image, ImageDraw

from langpolicy.perception.detection import Detection
from langpolicy.sim.objects import COLOR_RGBA, OBJECT_CLASSES


def draw_detections(image: np.ndarray, detections: Sequence[Detection]) -> Image.Image:
    """(H, W, 3) uint8 -> a PIL image with each box outlined in its class colour, labelled
    with its rank, class and score."""
    out = Image.fromarray(image).convert("RGB")
    draw = ImageDraw.Draw(out)
    h, w = image.shape[:2]
    for rank, d in enumerate(detections):
        x0, y0, x1, y1 = d.bbox
        rgba = COLOR_RGBA[OBJECT_CLASSES[d.class_index].color]
        colour = tuple(int(255 * c) for c in rgba[:3])
        draw.rectangle([x0 * w, y0 * h, x1 * w, y1 * h], outline=colour, width=2)
        label = f"{rank}: {d.class_id} {d.score:.2f}"
        ty = max(0.0, y0 * h - 11)
        tw = draw.textlength(label)
        draw.rectangle([x0 * w, ty, x0 * w + tw + 2, ty + 10], fill=(0, 0, 0))
        draw.text((x0 * w + 1, ty - 1), label, fill=(255, 255, 255))
    return out

"""Tiny synthetic detector data: coloured rectangles on a plain background."""

from __future__ import annotations

import numpy as np

from langpolicy.perception.images import ImageSet
from langpolicy.perception.network import NetworkConfig

TINY_NETWORK = NetworkConfig(input_height=32, input_width=64, widths=(8, 8, 16, 16), head=8)


def synthetic_image_set(n: int = 16, seed: int = 0) -> ImageSet:
    """n images (32, 64) with 1-3 rectangles each; class = colour index 0..2."""
    rng = np.random.default_rng(seed)
    colours = np.array([[220, 30, 30], [30, 200, 30], [30, 30, 220]], dtype=np.uint8)
    images = np.full((n, 32, 64, 3), 180, dtype=np.uint8)
    boxes = np.zeros((n, 6, 4), dtype=np.float32)
    classes = np.full((n, 6), -1, dtype=np.int16)
    for i in range(n):
        for k in range(int(rng.integers(1, 4))):
            x0 = k * 20 + int(rng.integers(0, 6))
            y0 = int(rng.integers(0, 16))
            w, h = int(rng.integers(8, 13)), int(rng.integers(8, 15))
            c = int(rng.integers(0, 3))
            images[i, y0 : y0 + h, x0 : x0 + w] = colours[c]
            boxes[i, k] = (x0 / 64, y0 / 32, (x0 + w) / 64, (y0 + h) / 32)
            classes[i, k] = c
    return ImageSet(images, boxes, classes, np.arange(n), np.zeros(n, dtype=np.int8))

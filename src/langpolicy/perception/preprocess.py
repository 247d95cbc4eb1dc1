"""Camera images to network inputs: validation and the area resize shared by training and use."""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from langpolicy.constants import IMAGE_HEIGHT, IMAGE_WIDTH
from langpolicy.errors import InvalidInputError


def check_images(images: np.ndarray) -> np.ndarray:
    """(H, W, 3) or (B, H, W, 3) uint8 camera images at 569x320 -> (B, H, W, 3)."""
    if not isinstance(images, np.ndarray):
        raise InvalidInputError(f"image must be a numpy array, got {type(images).__name__}")
    if images.dtype != np.uint8:
        raise InvalidInputError(f"image must be uint8 RGB, got dtype {images.dtype}")
    batch = images[None] if images.ndim == 3 else images
    if batch.ndim != 4 or batch.shape[1:] != (IMAGE_HEIGHT, IMAGE_WIDTH, 3):
        raise InvalidInputError(
            f"image must have shape ({IMAGE_HEIGHT}, {IMAGE_WIDTH}, 3) (the benchmark's camera), "
            f"got {images.shape}"
        )
    return batch


def to_input(images: np.ndarray, size: tuple[int, int]) -> torch.Tensor:
    """Camera images (B, 320, 569, 3) uint8 -> (B, 3, h, w) float in [0, 1], area-resized."""
    batch = check_images(images)
    if not batch.flags.writeable:  # e.g. decoded PNGs; torch wants writable memory
        batch = batch.copy()
    x = torch.from_numpy(np.ascontiguousarray(batch)).permute(0, 3, 1, 2)
    x = x.float().div_(255.0)
    if tuple(x.shape[-2:]) != size:
        x = F.interpolate(x, size=size, mode="area")
    return x


def downsample(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """One camera image -> (h, w, 3) uint8 as the network sees it (stored training images)."""
    x = to_input(image, size)[0].mul_(255.0).round_().clamp_(0, 255)
    out: np.ndarray = x.byte().permute(1, 2, 0).numpy()
    return out


def from_stored(images: np.ndarray) -> torch.Tensor:
    """Stored (B, h, w, 3) uint8 training images -> (B, 3, h, w) float in [0, 1]."""
    return torch.from_numpy(np.ascontiguousarray(images)).permute(0, 3, 1, 2).float().div_(255.0)

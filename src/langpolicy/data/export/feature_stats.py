"""Running min / max / mean / std / count of exported features (LeRobot's meta/stats.json)."""

from __future__ import annotations

from typing import Any

import numpy as np


class RunningStats:
    """Statistics over the rows of (N, D) arrays, accumulated in float64."""

    def __init__(self) -> None:
        self.count = 0
        self.sum: np.ndarray | None = None
        self.sumsq: np.ndarray | None = None
        self.min: np.ndarray | None = None
        self.max: np.ndarray | None = None

    def add(self, rows: np.ndarray) -> None:
        """Add (N, D) rows (a 1-d array counts as N rows of one value)."""
        x = np.asarray(rows, dtype=np.float64)
        x = x.reshape(len(x), -1)
        if len(x) == 0:
            return
        lo, hi = x.min(axis=0), x.max(axis=0)
        if self.sum is None or self.sumsq is None or self.min is None or self.max is None:
            self.sum, self.sumsq, self.min, self.max = x.sum(0), (x * x).sum(0), lo, hi
        else:
            self.sum += x.sum(0)
            self.sumsq += (x * x).sum(0)
            self.min, self.max = np.minimum(self.min, lo), np.maximum(self.max, hi)
        self.count += len(x)

    def as_json(self, shape: tuple[int, ...] | None = None) -> dict[str, Any]:
        """min, max, mean, std (population) and count; values reshaped to `shape` if given."""
        if self.sum is None or self.sumsq is None or self.min is None or self.max is None:
            return {}
        mean = self.sum / self.count
        std = np.sqrt(np.maximum(self.sumsq / self.count - mean * mean, 0.0))

        def out(v: np.ndarray) -> Any:
            return (v.reshape(shape) if shape is not None else v).tolist()

        return {
            "min": out(self.min),
            "max": out(self.max),
            "mean": out(mean),
            "std": out(std),
            "count": [self.count],
        }


class ImageStats:
    """Per-channel statistics of uint8 RGB frames, scaled to [0, 1] as LeRobot stores them
    ((3, 1, 1) each); `count` is the number of frames. Kept as exact 256-bin histograms."""

    def __init__(self) -> None:
        self.hist = np.zeros((3, 256), dtype=np.int64)
        self.frames = 0

    def add(self, frames: np.ndarray) -> None:
        """Add (N, H, W, 3) uint8 frames."""
        for c in range(3):
            self.hist[c] += np.bincount(frames[..., c].reshape(-1), minlength=256)
        self.frames += len(frames)

    def as_json(self) -> dict[str, Any]:
        if self.frames == 0:
            return {}
        levels = np.arange(256) / 255.0
        n = self.hist.sum(axis=1)
        mean = (self.hist * levels).sum(axis=1) / n
        var = (self.hist * levels**2).sum(axis=1) / n - mean**2
        seen = self.hist > 0
        lo = np.array([levels[row].min() for row in seen])
        hi = np.array([levels[row].max() for row in seen])

        def out(v: np.ndarray) -> Any:
            return v.reshape(3, 1, 1).tolist()

        return {
            "min": out(lo),
            "max": out(hi),
            "mean": out(mean),
            "std": out(np.sqrt(np.maximum(var, 0.0))),
            "count": [self.frames],
        }

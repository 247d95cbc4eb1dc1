"""The compact detection CNN: a 4-stage backbone, a 2-level top-down path, centre-point heads."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from langpolicy.constants import IMAGE_HEIGHT, IMAGE_WIDTH
from langpolicy.errors import InvalidInputError
from langpolicy.sim.objects import OBJECT_CLASSES

N_CLASSES = len(OBJECT_CLASSES)
# Output channels: 1 centre heatmap, N_CLASSES class logits, 2 box size, 2 centre offset.
HEAT = slice(0, 1)
CLS = slice(1, 1 + N_CLASSES)
SIZE = slice(1 + N_CLASSES, 3 + N_CLASSES)
OFFSET = slice(3 + N_CLASSES, 5 + N_CLASSES)
N_OUT = 5 + N_CLASSES


@dataclass(frozen=True)
class NetworkConfig:
    """Sizes of the detector; the defaults are what the shipped detector uses."""

    input_height: int = IMAGE_HEIGHT // 2
    """The camera image is area-resized to (input_height, input_width) before the network."""
    input_width: int = IMAGE_WIDTH // 2
    widths: tuple[int, int, int, int] = (24, 32, 64, 96)
    head: int = 48
    coord_channels: bool = True
    """Two extra input channels with x and y in [0, 1]: apparent size depends on where an
    object stands, and small and large bowls are told apart by size."""

    def __post_init__(self) -> None:
        if self.input_height < 16 or self.input_width < 16:
            raise InvalidInputError(
                f"input_height and input_width must be >= 16, got "
                f"{self.input_height}, {self.input_width}"
            )
        if len(self.widths) != 4 or min(self.widths) < 1 or self.head < 1:
            raise InvalidInputError(
                f"widths must be 4 positive ints and head >= 1, got {self.widths}, {self.head}"
            )

    @property
    def grid(self) -> tuple[int, int]:
        """(rows, cols) of the output grid: stride 4 on the network input."""
        return (-(-self.input_height // 4), -(-self.input_width // 4))

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["widths"] = list(self.widths)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> NetworkConfig:
        names = {f.name for f in fields(cls)}
        bad = sorted(set(d) - names)
        if bad:
            raise InvalidInputError(f"unknown detector config keys {bad}; valid: {sorted(names)}")
        d = dict(d)
        if "widths" in d:
            d["widths"] = tuple(int(w) for w in d["widths"])
        return cls(**d)


def _conv(c_in: int, c_out: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, 3, stride, 1, bias=False), nn.BatchNorm2d(c_out), nn.ReLU(True)
    )


class DetectorNet(nn.Module):
    """(B, 3, H, W) float images in [0, 1] -> (B, N_OUT, H/4, W/4) raw head outputs."""

    def __init__(self, config: NetworkConfig | None = None) -> None:
        super().__init__()
        self.config = cfg = config or NetworkConfig()
        w1, w2, w3, w4 = cfg.widths
        c_in = 5 if cfg.coord_channels else 3
        self.stage1 = _conv(c_in, w1, 2)  # stride 2
        self.stage2 = nn.Sequential(_conv(w1, w2, 2), _conv(w2, w2))  # stride 4
        self.stage3 = nn.Sequential(_conv(w2, w3, 2), _conv(w3, w3))  # stride 8
        self.stage4 = nn.Sequential(_conv(w3, w4, 2), _conv(w4, w4), _conv(w4, w4))  # 16
        self.lateral3 = nn.Conv2d(w3, w4, 1)
        self.merge3 = _conv(w4, cfg.head)
        self.lateral2 = nn.Conv2d(w2, cfg.head, 1)
        self.merge2 = _conv(cfg.head, cfg.head)
        self.out = nn.Conv2d(cfg.head, N_OUT, 1)
        # Start the heatmap at p = 0.01 so that the focal loss is not swamped at step 0.
        assert self.out.bias is not None
        with torch.no_grad():
            self.out.bias[HEAT] = -4.6

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.config.coord_channels:
            b, _, h, w = x.shape
            ys = torch.linspace(0, 1, h, dtype=x.dtype).view(1, 1, h, 1).expand(b, 1, h, w)
            xs = torch.linspace(0, 1, w, dtype=x.dtype).view(1, 1, 1, w).expand(b, 1, h, w)
            x = torch.cat([x, xs, ys], dim=1)
        x2 = self.stage2(self.stage1(x))  # (B, w2, H/4, W/4)
        x3 = self.stage3(x2)  # (B, w3, H/8, W/8)
        x4 = self.stage4(x3)  # (B, w4, H/16, W/16)
        y = self.merge3(self.lateral3(x3) + F.interpolate(x4, size=x3.shape[-2:]))
        y = self.merge2(self.lateral2(x2) + F.interpolate(y, size=x2.shape[-2:]))
        out: torch.Tensor = self.out(y)  # (B, N_OUT, H/4, W/4)
        return out

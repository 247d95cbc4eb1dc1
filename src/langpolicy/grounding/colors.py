"""Colour words the parser never saw, grounded by how the colour looks.

MiniLM knows little about hue: on its own, "maroon" lies nearer "green" than "red", and
"canary" nearer "orange" than "yellow" (docs/grounding.md gives the table). A word the
parser's corpus never held is therefore looked up in a colour-naming survey, the xkcd
colour survey's 949 names with their sRGB values (`matplotlib.colors.XKCD_COLORS`), then
CSS's 148 (`CSS4_COLORS`), and compared with the tabletop's own colours
(`sim.objects.COLOR_RGBA`) in CIELAB:

    dE(c1, c2) = || Lab(c1) - Lab(c2) ||          (CIE76)

A word names every tabletop colour within `NEAR_DE` of it, nearest first, or the nearest
alone when none is that near: "salmon" (#ff796c) lies 33 dE from the table's red and 48 from
its pink, so it fits either, and with a red and a pink bowl on the table the robot asks
which. A colour with chroma below `ACHROMATIC_CHROMA` (black, white, greys) is "other",
since every tabletop colour is saturated. Of the 47 training
colour words of the parser found in the survey, CIE76 puts 45 with their own colour ("light
blue" and "sky blue" land nearer the tabletop's pink, which is lighter than its blue); a
hue-angle rule put "rose" and "pinkish" with red. Only words outside the parser's corpus
are read this way.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import cache
from typing import Final

import numpy as np

from langpolicy.sim.objects import COLOR_RGBA

ACHROMATIC_CHROMA: Final[float] = 15.0
"""CIELAB chroma sqrt(a^2 + b^2) below which a colour counts as achromatic; the tabletop's
least saturated colour (pink) has chroma 62, a mid grey 0."""
NEAR_DE: Final[float] = 50.0
"""A colour word names each tabletop colour within this CIE76 distance of it. The nearest
two tabletop colours (green and yellow) are 67 dE apart and red and pink 70, so a word
within 50 of two of them lies between the pair; a word far from all (navy is 71 from the
blue) names its nearest alone."""
_WHITE_D65: Final = np.array([0.95047, 1.0, 1.08883])
_SRGB_TO_XYZ: Final = np.array(
    [[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]]
)


def srgb_to_lab(rgb: np.ndarray) -> np.ndarray:
    """sRGB in [0, 1] (..., 3) -> CIELAB (..., 3), D65 white (IEC 61966-2-1, CIE 1976)."""
    c = np.asarray(rgb, dtype=np.float64)
    linear = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    xyz = linear @ _SRGB_TO_XYZ.T / _WHITE_D65
    d = 6 / 29
    f = np.where(xyz > d**3, np.cbrt(xyz), xyz / (3 * d * d) + 4 / 29)
    return np.stack(
        [116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]), 200 * (f[..., 1] - f[..., 2])],
        axis=-1,
    )


@cache
def color_names() -> Mapping[str, tuple[float, float, float]]:
    """Colour name (lower case, words separated by spaces) -> sRGB in [0, 1]."""
    import matplotlib.colors as mcolors

    names: dict[str, tuple[float, float, float]] = {}
    for key, value in mcolors.XKCD_COLORS.items():
        names[key.removeprefix("xkcd:")] = mcolors.to_rgb(value)
    for key, value in mcolors.CSS4_COLORS.items():
        names.setdefault(key, mcolors.to_rgb(value))
    return names


def tabletop_colors(name: str) -> tuple[str, ...] | None:
    """The tabletop colours (`COLOR_RGBA`'s names) that the colour name `name` looks like,
    nearest first: every one within `NEAR_DE`, else the nearest alone; ("other",) for an
    achromatic colour; None when `name` is not a colour name."""
    rgb = color_names().get(name.lower().strip())
    if rgb is None:
        return None
    lab = srgb_to_lab(np.array(rgb))
    if float(np.hypot(lab[1], lab[2])) < ACHROMATIC_CHROMA:
        return ("other",)
    distance = {
        k: float(np.linalg.norm(lab - srgb_to_lab(np.array(v[:3])))) for k, v in COLOR_RGBA.items()
    }
    ranked = sorted(distance, key=lambda k: distance[k])
    near = tuple(k for k in ranked if distance[k] <= NEAR_DE)
    return near or (ranked[0],)


def tabletop_color(name: str) -> str | None:
    """The tabletop colour (or "other") that the colour name `name` looks like most; None
    when `name` is not a colour name."""
    colors = tabletop_colors(name)
    return colors[0] if colors else None

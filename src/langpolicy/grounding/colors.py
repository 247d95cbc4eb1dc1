"""Colour words the parser never saw, grounded by how the colour looks.

MiniLM knows little about hue: on its own, "maroon" lies nearer "green" than "red", and
"canary" nearer "orange" than "yellow" (docs/grounding.md gives the table). A word the
parser's corpus never held is therefore looked up in a colour-naming survey, the xkcd
colour survey's 949 names with their sRGB values (`matplotlib.colors.XKCD_COLORS`), then
CSS's 148 (`CSS4_COLORS`), and compared with the tabletop's own colours
(`sim.objects.COLOR_RGBA`) in CIELAB:

    dE(c1, c2) = || Lab(c1) - Lab(c2) ||          (CIE76)

The nearest tabletop colour names it. Against a scene, it refers to the colour on the table
that it looks most like, as a person says "the salmon bowl" of the pinkest bowl in view
(`nearest_seen`), provided that colour lies within `COLOR_MARGIN` of the name's nearest
tabletop colour ("salmon" is nearer the table's red, 33, than its pink, 48). A colour with
chroma below `ACHROMATIC_CHROMA` (black, white, greys) is "other", since every
tabletop colour is saturated. Of the 47 training
colour words of the parser found in the survey, CIE76 puts 45 with their own colour ("light
blue" and "sky blue" land nearer the tabletop's pink, which is lighter than its blue); a
hue-angle rule put "rose" and "pinkish" with red. Only words outside the parser's corpus
are read this way.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from functools import cache
from typing import Final

import numpy as np

from langpolicy.sim.objects import COLOR_RGBA

ACHROMATIC_CHROMA: Final[float] = 15.0
"""CIELAB chroma sqrt(a^2 + b^2) below which a colour counts as achromatic; the tabletop's
least saturated colour (pink) has chroma 62, a mid grey 0."""
COLOR_MARGIN: Final[float] = 20.0
"""dE (CIE76) beyond the nearest tabletop colour within which another tabletop colour also
fits a colour name. The parser's own training colour words found in the survey lie at most
17.5 beyond their nearest ("light blue": 70.4 from the table's pink, 87.9 from its blue; the
rest 0 but "sky blue", 6.3): 20 is that rounded up, so the rule lets each of them name its
labelled colour."""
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


def tabletop_color(name: str) -> str | None:
    """The tabletop colour (`COLOR_RGBA`'s names) or "other" that the colour name `name`
    looks like most; None when `name` is not a colour name."""
    distances = _distances(name)
    if distances is None:
        return None
    return min(distances, key=lambda k: distances[k]) if distances else "other"


def tabletop_colors(name: str) -> frozenset[str] | None:
    """Every tabletop colour that the colour name `name` fits: the nearest and those within
    `COLOR_MARGIN` of it; {"other"} for an achromatic colour; None when `name` is not a
    colour name."""
    distances = _distances(name)
    if distances is None:
        return None
    if not distances:
        return frozenset({"other"})
    nearest = min(distances.values())
    return frozenset(k for k, d in distances.items() if d <= nearest + COLOR_MARGIN)


def nearest_seen(name: str, seen: Collection[str]) -> str | None:
    """The colour among `seen` (tabletop colour names) that the colour name `name` looks
    most like, if it is one that `name` fits (`tabletop_colors`); None when none is."""
    fits = tabletop_colors(name) or frozenset()
    distances = _distances(name) or {}
    candidates = [c for c in seen if c in fits and c in distances]
    return min(candidates, key=lambda c: distances[c]) if candidates else None


def _distances(name: str) -> dict[str, float] | None:
    """dE from the colour `name` to each tabletop colour; {} when it is achromatic."""
    rgb = color_names().get(name.lower().strip())
    if rgb is None:
        return None
    lab = srgb_to_lab(np.array(rgb))
    if float(np.hypot(lab[1], lab[2])) < ACHROMATIC_CHROMA:
        return {}
    return {k: float(np.linalg.norm(lab - v)) for k, v in _table_lab().items()}


@cache
def _table_lab() -> dict[str, np.ndarray]:
    return {k: srgb_to_lab(np.array(v[:3])) for k, v in COLOR_RGBA.items()}

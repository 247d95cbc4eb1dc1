"""Colour names grounded by appearance: CIELAB against textbook values, survey names to
the tabletop's colours."""

from __future__ import annotations

import numpy as np
import pytest

from langpolicy.grounding import colors
from langpolicy.grounding.colors import (
    ACHROMATIC_CHROMA,
    NEAR_DE,
    srgb_to_lab,
    tabletop_color,
    tabletop_colors,
)
from langpolicy.sim.objects import COLOR_RGBA


def test_srgb_to_lab_matches_the_textbook_values() -> None:
    # CIE 1976 L*a*b* of sRGB primaries under D65 (e.g. Lindbloom's calculator)
    assert srgb_to_lab(np.array([1.0, 1.0, 1.0])) == pytest.approx([100.0, 0.0, 0.0], abs=0.05)
    assert srgb_to_lab(np.array([1.0, 0.0, 0.0])) == pytest.approx([53.24, 80.09, 67.20], abs=0.1)
    assert srgb_to_lab(np.array([0.0, 0.0, 1.0])) == pytest.approx([32.30, 79.19, -107.86], abs=0.1)
    assert srgb_to_lab(np.array([0.0, 0.0, 0.0])) == pytest.approx([0.0, 0.0, 0.0], abs=1e-6)


def test_srgb_to_lab_converts_a_batch_colour_by_colour() -> None:
    lab = srgb_to_lab(np.array([[1.0, 1.0, 1.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]))
    assert lab.shape == (3, 3)
    assert lab[2] == pytest.approx([53.24, 80.09, 67.20], abs=0.1)


def test_srgb_to_lab_on_both_segments_of_each_piecewise_curve() -> None:
    # mid grey: sRGB's power segment, CIE's cube root: L* = 116 ((0.555/1.055)^2.4)^(1/3) - 16
    assert srgb_to_lab(np.array([0.5, 0.5, 0.5])) == pytest.approx([53.39, 0.0, 0.0], abs=0.01)
    # a very dark grey: sRGB's linear segment (0.02 / 12.92 = 0.001548) and CIE's linear one
    # (Y below (6/29)^3 = 0.008856: L* = 903.3 Y = 1.398)
    assert srgb_to_lab(np.array([0.02, 0.02, 0.02])) == pytest.approx([1.398, 0.0, 0.0], abs=0.002)
    # just past sRGB's knee 0.04045 the two segments meet: 0.04045 / 12.92 = 0.003131
    below, above = srgb_to_lab(np.array([0.04045] * 3)), srgb_to_lab(np.array([0.0405] * 3))
    assert below[0] == pytest.approx(903.3 * 0.0031308, abs=0.002)
    assert 0 < above[0] - below[0] < 0.01


def test_survey_names_map_to_the_tabletop_colour_they_look_like() -> None:
    assert tabletop_color("scarlet") == "red"
    assert tabletop_color("Emerald") == "green"
    assert tabletop_color("sapphire") == "blue"
    assert tabletop_color("mustard") == "yellow"
    assert tabletop_color("bubblegum") == "pink"


def test_achromatic_colours_are_other_on_both_sides_of_the_chroma_edge() -> None:
    assert tabletop_color("black") == tabletop_color("grey") == "other"
    lab = srgb_to_lab(np.array([0.85, 0.12, 0.10]))
    assert np.hypot(lab[1], lab[2]) > ACHROMATIC_CHROMA  # the tabletop red is chromatic


def test_a_word_that_is_no_colour_name_gives_none() -> None:
    assert tabletop_color("cup") is None
    assert tabletop_color("please") is None


def test_a_colour_between_two_tabletop_colours_names_both_nearest_first() -> None:
    # xkcd salmon #ff796c: 33.1 dE from the table's red, 47.8 from its pink, 75.9 from its
    # yellow; lime: 41.9 from green, 49.9 from yellow; navy #01153e: 71.3 from blue, the
    # nearest, so it names blue alone
    assert NEAR_DE == 50.0
    assert tabletop_colors("salmon") == ("red", "pink")
    assert tabletop_colors("lime") == ("green", "yellow")
    assert tabletop_colors("navy") == ("blue",)
    assert tabletop_colors("scarlet") == ("red",)
    assert tabletop_colors("grey") == ("other",)
    assert tabletop_colors("please") is None
    assert tabletop_color("salmon") == "red"  # the nearest


def test_near_de_on_both_sides_of_its_edge(monkeypatch: pytest.MonkeyPatch) -> None:
    # a colour half way (in sRGB) between the table's red and pink
    red, pink = np.array(COLOR_RGBA["red"][:3]), np.array(COLOR_RGBA["pink"][:3])
    mid = (red + pink) / 2
    monkeypatch.setattr(colors, "color_names", lambda: {"between": tuple(mid)})
    lab = srgb_to_lab(mid)
    d_red = float(np.linalg.norm(lab - srgb_to_lab(red)))
    d_pink = float(np.linalg.norm(lab - srgb_to_lab(pink)))
    near, far = sorted([("red", d_red), ("pink", d_pink)], key=lambda kv: kv[1])
    monkeypatch.setattr(colors, "NEAR_DE", far[1])  # at the edge: both
    assert tabletop_colors("between") == (near[0], far[0])
    monkeypatch.setattr(colors, "NEAR_DE", far[1] - 1e-6)  # just inside: the nearer alone
    assert tabletop_colors("between") == (near[0],)
    monkeypatch.setattr(colors, "NEAR_DE", near[1] - 1e-6)  # none that near: the nearest
    assert tabletop_colors("between") == (near[0],)

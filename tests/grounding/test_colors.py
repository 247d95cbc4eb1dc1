"""Colour names grounded by appearance: CIELAB against textbook values, survey names to
the tabletop's colours."""

from __future__ import annotations

import numpy as np
import pytest

from langpolicy.grounding.colors import (
    ACHROMATIC_CHROMA,
    COLOR_MARGIN,
    nearest_seen,
    srgb_to_lab,
    tabletop_color,
    tabletop_colors,
)


def test_srgb_to_lab_matches_the_textbook_values() -> None:
    # CIE 1976 L*a*b* of sRGB primaries under D65 (e.g. Lindbloom's calculator)
    assert srgb_to_lab(np.array([1.0, 1.0, 1.0])) == pytest.approx([100.0, 0.0, 0.0], abs=0.05)
    assert srgb_to_lab(np.array([1.0, 0.0, 0.0])) == pytest.approx([53.24, 80.09, 67.20], abs=0.1)
    assert srgb_to_lab(np.array([0.0, 0.0, 1.0])) == pytest.approx([32.30, 79.19, -107.86], abs=0.1)
    assert srgb_to_lab(np.array([0.0, 0.0, 0.0])) == pytest.approx([0.0, 0.0, 0.0], abs=1e-6)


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


def test_a_colour_between_two_of_the_tables_fits_both_within_the_margin() -> None:
    # dE by hand from the xkcd sRGB values and the table's colours (CIE76):
    # salmon #ff796c: red 33.1, pink 47.8 (14.7 beyond the nearest: inside the margin)
    assert COLOR_MARGIN == 20.0
    assert tabletop_color("salmon") == "red"
    assert tabletop_colors("salmon") == {"red", "pink"}
    # light blue #95d0fc: pink 70.4, blue 87.9 (17.5 beyond: inside)
    assert tabletop_colors("light blue") == {"pink", "blue"}


def test_a_colour_past_the_margin_fits_only_its_nearest() -> None:
    # lavender #c79fef: pink 36.1, blue 60.4 (24.3 beyond: outside)
    assert tabletop_colors("lavender") == {"pink"}
    # coral #fc5a50: red 19.4, pink 55.0 (35.6 beyond)
    assert tabletop_colors("coral") == {"red"}


def test_colour_sets_of_achromatic_and_non_colour_words() -> None:
    assert tabletop_colors("grey") == {"other"}
    assert tabletop_colors("please") is None


def test_the_nearest_seen_colour_within_the_margin() -> None:
    assert nearest_seen("salmon", ["pink", "green"]) == "pink"
    assert nearest_seen("salmon", ["pink", "red"]) == "red"
    assert nearest_seen("salmon", ["yellow", "green"]) is None  # yellow: 42.8 past the nearest
    assert nearest_seen("grey", ["red"]) is None

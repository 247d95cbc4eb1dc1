"""Count words: the place a sentence counts to, its first count word, in words or digits;
a count word after "a", "one", "two" is a share of the cup and counts nothing; no count
word counts 1. Grounded (hand-written beliefs): the k-th from each side of three cups, and
none past them or among fewer fitting objects."""

from __future__ import annotations

from dataclasses import replace

import pytest
from tests.grounding.test_resolve import THREE_CUPS, belief

from langpolicy.grounding.ordinal import rank_said
from langpolicy.grounding.resolve import ground


@pytest.mark.parametrize(
    ("text", "rank"),
    [
        ("pick up the second cup from the left", 2),
        ("pour some into the 3rd bowl on the right", 3),
        ("pour everything into the Fourth bowl from the left", 4),
        ("pick up the first cup on the left", 1),
        ("pick up the cup on the left", 1),
        ("pour a third into the bowl on the left", 1),  # a share, not a place
        ("pour two thirds into the second bowl", 2),  # "thirds" is no count word
        ("pour one fifth into the second bowl from the right", 2),
        ("grab the secondhand cup", 1),  # a word that only starts with one
    ],
)
def test_the_place_a_sentence_counts_to(text: str, rank: int) -> None:
    assert rank_said(text) == rank


@pytest.mark.parametrize(
    ("position", "rank", "target"),
    [("left", 1, "cup-blue"), ("left", 2, "cup-green"), ("left", 3, "cup-red"),
     ("right", 1, "cup-red"), ("right", 2, "cup-green"), ("right", 3, "cup-blue")],
)  # fmt: skip
def test_a_count_from_a_side_takes_that_place(position: str, rank: int, target: str) -> None:
    # THREE_CUPS left to right: blue (0.2), green (0.45), red (0.7)
    b = replace(belief(kind="cup", position=position), rank=rank)
    g = ground(b, "pick", THREE_CUPS)
    assert (g.status, g.target) == ("ok", target)


def test_a_count_past_the_objects_there_fits_none_and_says_it() -> None:
    b = replace(belief(kind="cup", position="left"), rank=4)
    g = ground(b, "pick", THREE_CUPS)
    assert g.status == "no_match"
    assert g.message.startswith("I see no fourth cup from the left.")
    # counted among the objects the rest of the sentence fits: the second red cup is none
    g = ground(replace(belief(kind="cup", color="red", position="left"), rank=2), "pick",
               THREE_CUPS)  # fmt: skip
    assert g.status == "no_match"

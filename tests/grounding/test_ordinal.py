"""Count words: the place a sentence counts to, its first count word, in words or digits;
a count word after "a", "one", "two" is a share of the cup and counts nothing; no count
word counts 1."""

from __future__ import annotations

import pytest

from langpolicy.grounding.ordinal import rank_said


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

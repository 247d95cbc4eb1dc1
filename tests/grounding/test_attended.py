"""`grounding.attended`: the word a slot attended is the whole word around its most
attended piece, padding is never read, and the kind slot passes over articles."""

from __future__ import annotations

import numpy as np
import pytest

from langpolicy.grounding.attended import ARTICLES, attended_word, sentence_tokens


@pytest.mark.parametrize(
    ("hot", "word"),
    [(0, "[CLS]"), (1, "pour"), (2, "tureen"), (3, "tureen"), (4, "tureen"), (5, "bowl")],
)
def test_the_attended_word_is_the_whole_word_around_the_most_attended_piece(
    hot: int, word: str
) -> None:
    tokens = ["[CLS]", "pour", "tu", "##re", "##en", "bowl"]
    weights = np.full(8, 0.01)  # longer than the tokens: padding after them
    weights[hot] = 0.9
    assert attended_word(tokens, weights) == word


def test_the_weights_of_padding_past_the_tokens_are_not_read() -> None:
    weights = np.array([0.1, 0.2, 0.3, 0.9])  # the padding's weight is the largest
    assert attended_word(["[CLS]", "red", "cup"], weights) == "cup"


def test_a_word_piece_run_at_the_very_end_is_joined() -> None:
    assert attended_word(["cup", "sal", "##mon"], np.array([0.0, 0.0, 1.0])) == "salmon"


def test_an_article_is_passed_over_for_the_next_most_attended_word() -> None:
    tokens = ["[CLS]", "pick", "up", "the", "feather", "[SEP]"]
    weights = np.array([0.0, 0.05, 0.05, 0.5, 0.3, 0.1])
    assert attended_word(tokens, weights) == "the"  # no skip: the most attended piece
    assert attended_word(tokens, weights, ARTICLES) == "feather"
    weights[4] = 0.6  # the noun attended most: the skip changes nothing
    assert attended_word(tokens, weights, ARTICLES) == "feather"


def test_only_articles_leave_the_most_attended_one() -> None:
    assert attended_word(["the", "a"], np.array([0.2, 0.8]), ARTICLES) == "a"


def test_a_word_piece_run_starting_the_sentence_is_joined_from_its_first_piece() -> None:
    assert attended_word(["sal", "##mon", "cup"], np.array([0.0, 1.0, 0.0])) == "salmon"
    # a piece with nothing before it stays itself, never wrapping round to the end
    assert attended_word(["##mon", "cup"], np.array([1.0, 0.0])) == "mon"


def test_sentence_tokens_are_minilms_pieces_padded_to_the_longest() -> None:
    short, long = sentence_tokens(["grab it", "pick up the teacup"])
    assert short[0] == long[0] == "[CLS]"
    assert len(short) == len(long)
    assert short[short.index("[SEP]") + 1 :] == ["[PAD]"] * (
        len(long) - len(short[: short.index("[SEP]") + 1])
    )
    words = long[1 : long.index("[SEP]")]
    assert "".join(w.removeprefix("##") for w in words) == "pickuptheteacup"

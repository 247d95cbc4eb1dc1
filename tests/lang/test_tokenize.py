"""Tokenizer: lower-casing, punctuation, non-ASCII letters, truncation warning, empty input."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from langpolicy.errors import InvalidInputError
from langpolicy.lang.describe import describe_pour
from langpolicy.lang.tokenize import TruncationWarning, tokenize
from langpolicy.sim.objects import object_class


def test_lowercases_and_splits_on_whitespace() -> None:
    assert tokenize("  Pour SOME\tinto the\nRed bowl ") == [
        "pour",
        "some",
        "into",
        "the",
        "red",
        "bowl",
    ]


def test_punctuation_and_digits_become_spaces() -> None:
    assert tokenize("Pick up the red cup, please!") == ["pick", "up", "the", "red", "cup", "please"]
    assert tokenize("don't use bowl#2...now") == ["don", "t", "use", "bowl", "now"]


def test_non_ascii_letters_are_dropped_and_other_symbols_split() -> None:
    assert tokenize("grab the café cup") == ["grab", "the", "caf", "cup"]
    assert tokenize("naïve—bowl") == ["nave", "bowl"]
    assert tokenize("cafe\u0301 \u00fcber") == ["cafe", "ber"]  # combining accent dropped too
    assert tokenize("красный cup") == ["cup"]


def test_empty_or_letter_free_text_gives_no_words() -> None:
    assert tokenize("") == []
    assert tokenize("  123 !?  ") == []


def test_long_text_is_truncated_with_a_warning() -> None:
    text = " ".join(f"w{'a' * i}" for i in range(1, 21))
    with pytest.warns(TruncationWarning, match="20 words; keeping the first 15"):
        words = tokenize(text)
    assert words == [f"w{'a' * i}" for i in range(1, 16)]
    with pytest.warns(TruncationWarning):
        assert tokenize("a b c", max_words=2) == ["a", "b"]


def test_text_within_the_limit_gives_no_warning() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert len(tokenize(" ".join(["cup"] * 15))) == 15


def test_generated_descriptions_tokenize_to_their_words_without_warning() -> None:
    scene = [object_class("bowl-small-round-red"), object_class("bowl-large-square-red")]
    rng = np.random.default_rng(0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for _ in range(200):
            text = describe_pour(scene, "bowl-small-round-red", "all", rng, heldout=True).text
            assert tokenize(text) == text.split()


def test_bad_arguments_are_rejected() -> None:
    with pytest.raises(InvalidInputError, match="str"):
        tokenize(None)  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match=r"max_words.*0"):
        tokenize("cup", max_words=0)
    with pytest.raises(InvalidInputError, match="got int: 5"):
        tokenize(5)  # type: ignore[arg-type]
    for bad in (True, 1.0, -3):
        with pytest.raises(InvalidInputError, match="max_words must be a positive int"):
            tokenize("cup", max_words=bad)  # type: ignore[arg-type]
    assert tokenize("cup", max_words=1) == ["cup"]


def test_combining_marks_inside_a_word_are_dropped_not_split_on() -> None:
    assert tokenize("na\u0308ive cafe\u0301s") == ["naive", "cafes"]
    assert tokenize("naïve") == ["nave"]  # a precomposed non-ASCII letter is dropped whole


def test_the_truncation_warning_points_at_the_caller() -> None:
    import langpolicy.lang.tokenize as module
    from langpolicy.lang.tokenize import TruncationWarning

    with pytest.warns(TruncationWarning) as record:
        tokenize("a b c", max_words=2)
    # the caller's line, not tokenize's own (mutmut's trampoline may stand in between, so
    # the exact caller is not asserted)
    assert record[0].filename != module.__file__

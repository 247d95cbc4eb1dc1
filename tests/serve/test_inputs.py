"""The page's input checks: each bad seed or sentence is refused with what to do, each
limit on both sides of its edge."""

from __future__ import annotations

import pytest

from langpolicy.errors import InvalidInputError
from langpolicy.serve.inputs import MAX_CHARS, check_seed, check_text

MAX_SEED = 2**32 - 1  # the simulator's seed range, langpolicy.constants


@pytest.mark.parametrize(("value", "seed"), [(0, 0), (7.0, 7), (" 12 ", 12), (MAX_SEED, MAX_SEED)])
def test_a_seed_in_range_is_taken_as_an_int(value: object, seed: int) -> None:
    assert check_seed(value) == seed and isinstance(check_seed(value), int)


@pytest.mark.parametrize(
    ("value", "message"),
    [
        (None, "the seed box is empty; give an integer in \\[0, 4294967295\\]"),
        ("", "the seed box is empty"),
        (-1, "seed must be an integer in \\[0, 4294967295\\], got -1"),
        (MAX_SEED + 1, f"got {MAX_SEED + 1}"),
        (2.5, "seed must be an integer .*got 2.5"),
        ("seven", "got 'seven'"),
    ],
)
def test_a_seed_out_of_range_or_not_an_integer_is_refused(value: object, message: str) -> None:
    with pytest.raises(InvalidInputError, match=message):
        check_seed(value)


def test_a_sentence_of_the_longest_length_passes_and_one_more_character_does_not() -> None:
    longest = ("pick up the red cup " * 20)[:MAX_CHARS]
    assert len(longest) == MAX_CHARS == 300
    assert check_text(longest, "pick") == longest.strip()
    too_long = longest + "x"
    with pytest.raises(InvalidInputError, match="has 301 characters; the robot reads at most 300"):
        check_text(too_long, "pick")
    with pytest.raises(InvalidInputError, match="has 10,000 characters"):
        check_text("a" * 10_000, "pick")


@pytest.mark.parametrize("text", ["", "   ", None])
def test_an_empty_sentence_says_what_to_say(text: object) -> None:
    with pytest.raises(InvalidInputError, match="the pour sentence is empty; say where to pour"):
        check_text(text, "pour")


@pytest.mark.parametrize(
    ("text", "shown"), [("pick up the 赤い cup", "'赤' 'い'"), ("grab the café cup", "'é'")]
)
def test_characters_the_policy_cannot_read_are_named(text: str, shown: str) -> None:
    with pytest.raises(InvalidInputError, match=f"cannot read \\({shown}\\)"):
        check_text(text, "pick")


def test_punctuation_alone_is_no_sentence_and_a_plain_one_is_stripped() -> None:
    with pytest.raises(InvalidInputError, match="holds no English word"):
        check_text("?!", "pick")
    assert check_text("  grab the red cup \n", "pick") == "grab the red cup"

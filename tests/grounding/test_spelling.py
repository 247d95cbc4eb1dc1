"""Typing slips: one edit (Damerau-Levenshtein distance 1) checked against hand-counted
pairs on both sides; each condition of the rule on both sides with a hand-made vocabulary
and word list (known, a word of its own, too short, two known words one edit away); through
the shipped grounder, "grene" is read as green and the sentence keeps its typed text, while
no word of the generator's and parser's word lists is ever rewritten; the grounding's
message and JSON say what was read."""

from __future__ import annotations

from dataclasses import replace

import pytest
from tests.grounding.test_resolve import belief, xs

from langpolicy.grounding.parser import Grounder, load_grounder
from langpolicy.grounding.resolve import ground
from langpolicy.grounding.spelling import MIN_LENGTH, Correction, Speller, one_edit
from langpolicy.lang import slot_words
from langpolicy.lang.vocabulary import SYNONYM_CLASSES


@pytest.mark.parametrize(
    ("a", "b", "expected"),
    [
        ("green", "grene", True),  # two neighbours swapped
        ("green", "gren", True),  # one letter deleted
        ("green", "greeen", True),  # one inserted
        ("green", "grean", True),  # one replaced
        ("bowl", "bowel", True),
        ("green", "green", False),  # no edit
        ("green", "gnere", False),  # two edits
        ("green", "gre", False),  # two deleted
        ("green", "nerge", False),
        ("square", "sqaure", True),
        ("square", "sqarue", False),  # two swaps
        ("bowl", "bowls", True),  # a letter added at the end: the shorter is a prefix
        ("abcd", "abdx", False),  # two replaced, where a swap test could be fooled
    ],
)
def test_one_edit_against_hand_counted_pairs(a: str, b: str, expected: bool) -> None:
    assert one_edit(a, b) is expected and one_edit(b, a) is expected


def _speller(vocabulary: set[str], words_of_their_own: frozenset[str] = frozenset()) -> Speller:
    return Speller(vocabulary, lambda w: w in words_of_their_own)


def test_a_slip_from_one_known_word_is_read_as_it() -> None:
    sp = _speller({"green", "cup", "grab"})
    assert sp.reading("grene") == "green" and sp.reading("GRENE") == "green"
    fixed, corrections = sp.correct("Grab the Grene cup!")
    assert fixed == "Grab the green cup!" and corrections == (Correction("grene", "green"),)


def test_known_words_and_words_of_their_own_are_left() -> None:
    sp = _speller({"green", "pink", "blue", "bowl", "bowls"}, frozenset({"glue"}))
    assert sp.reading("green") is None  # known
    assert sp.reading("bowls") is None  # known, though one edit from the known "bowl"
    assert sp.reading("glue") is None  # one edit from "blue", but a word of its own
    assert sp.reading("blux") == "blue"  # the same edit, not a word: read
    assert sp.correct("grab the glue") == ("grab the glue", ())


def test_short_words_are_left() -> None:
    assert MIN_LENGTH == 4  # the hand-made words below are 3 and 4 letters long
    sp = _speller({"reds", "red"})
    assert sp.reading("rex") is None  # shorter than MIN_LENGTH, one edit from "red"
    assert sp.reading("redx") == "reds"  # MIN_LENGTH letters, one edit from "reds" only
    assert _speller({"red"}).reading("redd") is None  # the known word itself is too short


def test_two_known_words_one_edit_away_are_not_guessed() -> None:
    assert _speller({"green", "grey"}).reading("gren") is None
    assert _speller({"green"}).reading("gren") == "green"


def test_an_empty_vocabulary_reads_nothing_and_asks_no_word_list() -> None:
    def is_word(word: str) -> bool:
        raise AssertionError("MiniLM's word list was consulted for an empty vocabulary")

    assert Speller((), is_word).correct("grab the grene cup") == ("grab the grene cup", ())


@pytest.fixture(scope="module")
def shipped() -> Grounder:
    return load_grounder()


def test_the_shipped_grounder_reads_a_slip_and_keeps_the_typed_text(shipped: Grounder) -> None:
    belief = shipped.parse("grab the grene cup")
    assert belief.corrections == (Correction("grene", "green"),)
    assert belief.value("color") == "green" and belief.text == "grab the grene cup"
    assert shipped.parse("grab the green cup").corrections == ()


def test_no_word_of_the_word_lists_is_rewritten(shipped: Grounder) -> None:
    """The held-out, validation and parser-only words are words, not slips: none may be read
    as another (which would also leak training words into the held-out split)."""
    phrases = [p for c in SYNONYM_CLASSES for p in c.all_words]
    others = (slot_words.OTHER_NOUNS, slot_words.OTHER_COLORS)
    for cls in (*others, *slot_words.POSITION_WORDS.values()):
        phrases += cls.all_words
    phrases += [p for ps in slot_words.VALIDATION_WORDS.values() for p in ps]
    words = sorted({w for p in phrases for w in p.split()})
    assert len(words) > 150
    readings = {w: shipped.speller.reading(w) for w in words}
    assert {w: r for w, r in readings.items() if r is not None} == {}


def test_a_typing_slip_read_is_said_before_the_message() -> None:
    b = belief("grab the grene cup", kind="cup", color="green")
    plain = ground(b, "pick", xs(("cup-red", 0.2), ("cup-green", 0.6)))
    read = ground(replace(b, corrections=(Correction("grene", "green"),)), "pick",
                  xs(("cup-red", 0.2), ("cup-green", 0.6)))  # fmt: skip
    assert plain.message == "Picking up the green cup."
    assert read.message == 'Reading "grene" as "green". Picking up the green cup.'
    assert (read.status, read.target) == (plain.status, plain.target)
    assert read.to_json()["corrections"] == [{"word": "grene", "reading": "green"}]

"""`lang.noun_words`: the noun classifier's examples, validation words and held-out words
are apart from one another, and the words that measure are words the parser never saw."""

from __future__ import annotations

import itertools

from langpolicy.grounding.noun_kind import examples
from langpolicy.grounding.parser import load_grounder
from langpolicy.lang.noun_words import NOUN_KIND_HELDOUT, NOUN_KIND_VALIDATION
from langpolicy.lang.slot_words import OTHER_NOUNS, VALIDATION_WORDS
from langpolicy.lang.vocabulary import BOWL_NOUNS, CUP_NOUNS


def _words(lists: dict[str, tuple[str, ...]]) -> set[str]:
    return set(itertools.chain.from_iterable(lists.values()))


def test_no_word_is_in_two_lists() -> None:
    containers, things = examples()
    groups = {
        "containers": list(containers),
        "things": list(things),
        **{f"validation {k}": list(v) for k, v in NOUN_KIND_VALIDATION.items()},
        **{f"held-out {k}": list(v) for k, v in NOUN_KIND_HELDOUT.items()},
    }
    for (a, wa), (b, wb) in itertools.combinations(groups.items(), 2):
        assert not set(wa) & set(wb), (a, b, set(wa) & set(wb))
    for name, words in groups.items():
        assert len(words) == len(set(words)), name


def test_measuring_words_are_outside_the_parsers_vocabulary() -> None:
    vocabulary = load_grounder().vocabulary
    for word in _words(dict(NOUN_KIND_VALIDATION)) | _words(dict(NOUN_KIND_HELDOUT)):
        assert word not in vocabulary, word


def test_the_corpus_held_out_and_validation_nouns_are_measured_where_they_belong() -> None:
    assert set(OTHER_NOUNS.heldout_words) <= set(NOUN_KIND_HELDOUT["thing"])
    assert CUP_NOUNS.heldout in NOUN_KIND_HELDOUT["cup"]
    assert BOWL_NOUNS.heldout in NOUN_KIND_HELDOUT["bowl"]
    assert set(VALIDATION_WORDS["other object"]) <= set(NOUN_KIND_VALIDATION["thing"])
    assert set(VALIDATION_WORDS["cup noun"]) <= set(NOUN_KIND_VALIDATION["cup"])
    assert set(VALIDATION_WORDS["bowl noun"]) <= set(NOUN_KIND_VALIDATION["bowl"])

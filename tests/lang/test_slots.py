"""The parser's labelled corpus: labels are valid slot values, training draws never use a
held-out word, held-out draws do, and the labels agree with the words in the sentence."""

from __future__ import annotations

import re

import numpy as np
import pytest

from langpolicy.errors import InvalidInputError
from langpolicy.lang.slot_words import LANDMARK_RELATIONS, LANDMARK_VALIDATION
from langpolicy.lang.slots import (
    OTHER_COLORS,
    PARSER_WORDS,
    POSITION_VALIDATION,
    POSITION_WORDS,
    SLOT_VALUES,
    VALIDATION_WORDS,
    _with_position,
    sample_reference,
)
from langpolicy.lang.vocabulary import (
    BOWL_NOUNS,
    COLOR_WORDS,
    CUP_NOUNS,
    HELDOUT_WORDS,
    QUANTITY_WORDS,
    SIZE_WORDS,
)


def _has(text: str, phrase: str) -> bool:
    """`phrase` as whole words of `text`, whatever punctuation stands beside it."""
    return re.search(rf"(?<![\w']){re.escape(phrase)}(?![\w'])", text.lower()) is not None


def test_labels_are_slot_values_and_pick_sentences_say_no_quantity() -> None:
    rng = np.random.default_rng(0)
    no_amount = 0
    for i in range(800):
        ref = sample_reference(rng, "pick" if i % 2 else "pour")
        for slot, value in ref.labels.items():
            assert value in SLOT_VALUES[slot]
        if ref.subtask == "pick":
            assert ref.labels["quantity"] == "none"
        elif ref.labels["quantity"] == "none":  # a pour that says no amount
            no_amount += 1
            words = [w for q in ("some", "all") for w in QUANTITY_WORDS[q].all_words]
            assert not any(_has(ref.text, w) for w in words), ref.text
    assert 10 <= no_amount <= 65  # P_NO_AMOUNT = 0.08 of 400 pours


def test_training_references_use_no_heldout_word() -> None:
    rng = np.random.default_rng(1)
    held = [w for w in HELDOUT_WORDS if " " not in w] + [OTHER_COLORS.heldout]
    for i in range(1500):
        ref = sample_reference(rng, "pick" if i % 2 else "pour")
        assert not any(_has(ref.text, w) for w in held), ref.text


def test_heldout_references_use_heldout_words() -> None:
    rng = np.random.default_rng(2)
    refs = [sample_reference(rng, "pour", heldout=True) for _ in range(300)]
    held = (*HELDOUT_WORDS, OTHER_COLORS.heldout)
    assert sum(any(_has(r.text, w) for w in held) for r in refs) >= 0.95 * len(refs)


def test_a_labelled_colour_is_named_by_one_of_its_words() -> None:
    rng = np.random.default_rng(3)
    for i in range(600):
        ref = sample_reference(rng, "pick" if i % 2 else "pour", heldout=i % 3 == 0)
        color = ref.labels["color"]
        if color in COLOR_WORDS:
            words = (*COLOR_WORDS[color].all_words, *PARSER_WORDS[color])
            assert any(_has(ref.text, w) for w in words), (color, ref.text)
        elif color == "other":
            assert any(_has(ref.text, w) for w in OTHER_COLORS.all_words), ref.text
        else:  # a colour word names, if anything, the cup being poured ("the red mug")
            every = [w for c in COLOR_WORDS.values() for w in (*c.all_words, *PARSER_WORDS[c.name])]
            text = _without_landmark(ref.text.lower())
            text = _without_held_cup(text) if ref.subtask == "pour" else text
            assert not any(_has(text, w) for w in every), ref.text


_RELATIONS = (*LANDMARK_RELATIONS.all_words, *LANDMARK_VALIDATION)


def _without_landmark(text: str) -> str:
    """The sentence without "next to the [words] <cup or bowl noun>", the other object."""
    nouns = "|".join(re.escape(n) for n in (*CUP_NOUNS.words, *BOWL_NOUNS.words))
    relations = "|".join(re.escape(r) for r in _RELATIONS)
    return re.sub(rf"\b(?:{relations}) the (?:[a-z]+ ){{1,2}}?(?:{nouns})\b", "", text)


def test_an_object_placed_by_another_keeps_its_own_slots() -> None:
    """ "the cup next to the red bowl": about P_LANDMARK of the references that say no
    position and exclude nothing place their object so; the other object's colour or size
    is in the sentence, never in the labels, and held-out and validation relations stay in
    their splits."""
    rng = np.random.default_rng(15)
    counts = {"train": 0, "heldout": 0, "validation": 0}
    for i in range(2400):
        split = ("train", "heldout", "validation")[i % 3]
        ref = sample_reference(rng, ("pick", "pour")[i % 2], heldout=split == "heldout",
                               validation=split == "validation")  # fmt: skip
        text = ref.text.lower().rstrip(".!")
        rest = _without_landmark(text)
        if rest == text:
            continue
        counts[split] += 1
        said = {"train": LANDMARK_RELATIONS.words, "heldout": LANDMARK_RELATIONS.heldout_words,
                "validation": LANDMARK_VALIDATION}[split]  # fmt: skip
        assert any(_has(text, r) for r in said), (split, text)
        assert ref.labels["position"] == "none" and ref.labels["negated"] == "none"
        for slot in ("color", "size"):
            value = ref.labels[slot]
            if value == "none" or value == "other":
                continue
            words = COLOR_WORDS[value] if slot == "color" else SIZE_WORDS[value]
            extra = (*PARSER_WORDS.get(value, ()), *VALIDATION_WORDS.get(value, ()))
            assert any(_has(rest, w) for w in (*words.all_words, *extra)), (slot, text)
    # P_LANDMARK = 0.08 of the about 0.7 of references with no position and no negation
    for split, n in counts.items():
        assert 20 <= n <= 80, (split, n)


def _without_held_cup(text: str) -> str:
    """The sentence without "the [one or two words] <cup noun>", the cup being poured."""
    nouns = "|".join(re.escape(n) for n in sorted(CUP_NOUNS.all_words, key=len, reverse=True))
    return re.sub(rf"\bthe (?:[a-z]+ ){{0,2}}?(?:{nouns})\b", "", text, count=1)


def test_a_pour_sentence_may_name_the_cup_and_its_colour_but_labels_the_bowl() -> None:
    rng = np.random.default_rng(13)
    refs = [sample_reference(rng, "pour") for _ in range(1500)]
    held = [r.text.lower().rstrip(".!") for r in refs]
    held_refs = [
        (t, r) for t, r in zip(held, refs, strict=True)
        if _without_held_cup(t) != t and r.labels["kind"] != "cup"  # not "the cup" as the bowl
    ]  # fmt: skip
    assert len(held_refs) >= 100  # the structures that name the cup
    words = [w for c in COLOR_WORDS.values() for w in (*c.words, *PARSER_WORDS[c.name])]
    colored = [
        (t, r) for t, r in held_refs
        if any(_has(t, w) and not _has(_without_held_cup(t), w) for w in words)
    ]  # fmt: skip
    # the cup's own colour in about HELD_CUP_COLOR = 0.5 of them; the colour label is still
    # the bowl's: "none" when the bowl's colour is not said
    assert 0.3 * len(held_refs) <= len(colored) <= 0.7 * len(held_refs), len(held_refs)
    assert sum(r.labels["color"] == "none" for _, r in colored) >= 10


def test_validation_words_are_neither_training_nor_heldout_words() -> None:
    rng = np.random.default_rng(4)
    training = " ".join(sample_reference(rng, ("pick", "pour")[i % 2]).text for i in range(3000))
    heldout = " ".join(sample_reference(rng, "pour", heldout=True).text for _ in range(500))
    for word in (w for words in VALIDATION_WORDS.values() for w in words):
        assert not _has(training, word) and not _has(heldout, word), word


def test_validation_references_use_validation_words_for_the_slots_they_label() -> None:
    rng = np.random.default_rng(5)
    for i in range(300):
        ref = sample_reference(rng, ("pick", "pour")[i % 2], validation=True)
        for value in (ref.labels["size"], ref.labels["shape"]):  # quantity: "empty it", "it all"
            if value != "none":
                assert any(_has(ref.text, w) for w in VALIDATION_WORDS[value]), ref.text
    with pytest.raises(InvalidInputError, match="not both"):
        sample_reference(rng, "pick", heldout=True, validation=True)


def test_an_unknown_subtask_is_refused() -> None:
    with pytest.raises(InvalidInputError, match="valid: 'pick', 'pour'"):
        sample_reference(np.random.default_rng(0), "push")  # type: ignore[arg-type]


def test_a_labelled_position_is_said_by_its_words_and_held_out_ones_stay_held_out() -> None:
    rng = np.random.default_rng(6)
    counts = {"train": 0, "heldout": 0}
    for i in range(900):
        split = ("train", "heldout", "validation")[i % 3]
        ref = sample_reference(rng, ("pick", "pour")[i % 2], heldout=split == "heldout",
                               validation=split == "validation")  # fmt: skip
        value = ref.labels["position"]
        every = {v: (*c.words, *c.heldout_words, *POSITION_VALIDATION[v])
                 for v, c in POSITION_WORDS.items()}  # fmt: skip
        if value == "none":
            # position words appear only as a position; bare "left" / "right" also mean
            # other things ("until nothing is left"), which the parser reads in context
            others = [w for ws in every.values() for w in ws if w not in ("left", "right")]
            assert not any(_has(ref.text, w) for w in others), ref.text
            continue
        said = {"train": POSITION_WORDS[value].words,
                "heldout": POSITION_WORDS[value].heldout_words,
                "validation": POSITION_VALIDATION[value]}[split]  # fmt: skip
        assert any(_has(ref.text, w) for w in said), (split, value, ref.text)
        if split == "train":
            assert not any(_has(ref.text, w) for w in POSITION_WORDS[value].heldout_words)
        counts[split] = counts.get(split, 0) + 1
    # about P_POSITION = 0.2 of the 300 references of each split say a position
    assert 30 <= counts["train"] <= 90 and 30 <= counts["heldout"] <= 90


def test_a_position_word_goes_before_the_noun_a_position_phrase_after_it() -> None:
    assert _with_position("the red cup", "leftmost") == "the leftmost red cup"
    assert _with_position("the red cup", "on the left") == "the red cup on the left"
    assert _with_position("the bowl that is red", "in the middle") == (
        "the bowl that is red in the middle"
    )


def test_a_negated_reference_excludes_one_named_feature_and_labels_no_other() -> None:
    """ "the cup that is not green": negated = color, color = green, size and shape none;
    held-out and validation phrasings ("except", "apart from") stay in their splits."""
    rng = np.random.default_rng(14)
    cues = {"train": (" not ", "n't ", " but the ", " other than ", " besides ", " excluding ",
                      " aside from ", " rather than ", " instead of ", " anything but ", " non-"),
            "heldout": (" except ",),
            "validation": (" apart from ",)}  # fmt: skip
    counts = dict.fromkeys(cues, 0)
    for i in range(1800):
        split = ("train", "heldout", "validation")[i % 3]
        ref = sample_reference(rng, ("pick", "pour")[i % 2], heldout=split == "heldout",
                               validation=split == "validation")  # fmt: skip
        text = f" {ref.text.lower()} "
        if split == "train":
            assert " except " not in text and " apart from " not in text, ref.text
        f = ref.labels["negated"]
        if f == "none":
            continue
        counts[split] += 1
        assert ref.labels[f] not in ("none", "other"), ref.text
        assert all(ref.labels[g] == "none" for g in ("color", "size", "shape") if g != f)
        assert ref.labels["position"] == "none" and ref.labels["kind"] in ("cup", "bowl")
        assert any(c in text for c in cues[split]), (split, ref.text)
    # P_NEGATION = 0.12 of the references that name a tabletop feature of a cup or a bowl
    assert all(15 <= n <= 90 for n in counts.values()), counts


def test_the_only_negations_in_training_sentences_are_labelled_or_of_the_amount() -> None:
    """ "not" outside a negated reference is the amount's ("not all of it", "some, not all,":
    some)."""
    rng = np.random.default_rng(15)
    for i in range(1500):
        ref = sample_reference(rng, ("pick", "pour")[i % 2])
        if _has(ref.text, "not") and ref.labels["negated"] == "none":
            amounts = ("not all of it", "not everything", "not the whole thing", "not all,",
                       "not all", "do not empty", "do not keep any", "not too much",
                       "do not overdo it")  # fmt: skip
            assert any(_has(ref.text, a) for a in amounts), ref.text
            assert ref.labels["quantity"] in ("some", "all"), ref.text

"""Vocabulary and templates: richness, held-out words, word hygiene, structure counts."""

from __future__ import annotations

import re
from collections.abc import Iterable

import numpy as np
import pytest

from langpolicy.errors import InvalidInputError
from langpolicy.lang.templates import (
    MAX_WORDS,
    PICK_TEMPLATES,
    POUR_TEMPLATES,
    Template,
    count_fills,
    noun_phrase,
    phrase_patterns,
    pour_templates,
    render_all,
)
from langpolicy.lang.vocabulary import (
    BOWL_NOUNS,
    COLOR_WORDS,
    CUP_NOUNS,
    HELDOUT_WORDS,
    PICK_VERBS,
    POUR_VERBS,
    QUANTITY_WORDS,
    SHAPE_WORDS,
    SIZE_WORDS,
    SYNONYM_CLASSES,
    SynonymClass,
    feature_words,
    quantity_words,
)

WORD_RE = re.compile(r"^[a-z]+( [a-z]+)*$")
TEMPLATES = (*PICK_TEMPLATES, *POUR_TEMPLATES)


def _tokens(phrases: Iterable[str]) -> set[str]:
    return {tok for p in phrases for tok in p.split()}


def _fixed_tokens(template: Template) -> set[str]:
    return set(re.sub(r"\{[a-z_]+\}", " ", template.text).split())


def test_synonym_classes_are_at_least_as_rich_as_the_papers() -> None:
    assert len(PICK_VERBS.words) >= 9
    assert len(POUR_VERBS.words) >= 3
    assert len(CUP_NOUNS.words) >= 4
    assert len(BOWL_NOUNS.words) >= 4
    assert all(len(c.words) >= 3 for c in COLOR_WORDS.values())
    assert all(len(c.words) >= 5 for c in SIZE_WORDS.values())
    assert all(len(c.words) >= 2 for c in SHAPE_WORDS.values())
    assert all(len(c.words) >= 3 for c in QUANTITY_WORDS.values())


def test_every_class_has_heldout_words_apart_from_its_training_words() -> None:
    for cls in SYNONYM_CLASSES:
        assert not set(cls.heldout_words) & set(cls.words)
        assert cls.all_words == (*cls.words, cls.heldout, *cls.more_heldout)
    # the quantity classes hold three held-out phrases each, every other class one
    assert [len(c.heldout_words) for c in SYNONYM_CLASSES].count(3) == 2
    assert len(HELDOUT_WORDS) == len(SYNONYM_CLASSES) + 4 == len(set(HELDOUT_WORDS))


def test_a_class_with_one_heldout_word_draws_nothing_for_it() -> None:
    rng = np.random.default_rng(0)
    before = rng.bit_generator.state
    assert PICK_VERBS.choose(rng, heldout=True) == "snatch"
    assert rng.bit_generator.state == before
    some = QUANTITY_WORDS["some"]
    drawn = {some.choose(np.random.default_rng(k), heldout=True) for k in range(40)}
    assert drawn == {"a dash", "a splash", "a fraction"}


def test_words_are_lowercase_letters_and_spaces_only() -> None:
    for cls in SYNONYM_CLASSES:
        for word in cls.all_words:
            assert WORD_RE.match(word), word


def test_no_word_belongs_to_two_classes() -> None:
    seen: dict[str, str] = {}
    for cls in SYNONYM_CLASSES:
        for word in cls.all_words:
            assert word not in seen, f"{word!r} in {seen.get(word)!r} and {cls.name!r}"
            seen[word] = cls.name


def test_feature_and_noun_words_are_single_distinct_tokens() -> None:
    classes = [CUP_NOUNS, BOWL_NOUNS, *COLOR_WORDS.values(), *SIZE_WORDS.values()]
    classes += [*SHAPE_WORDS.values(), PICK_VERBS, POUR_VERBS]
    words = [w for c in classes for w in c.all_words]
    assert all(" " not in w for w in words)
    assert len(words) == len(set(words))


def test_some_and_all_quantity_words_share_no_token() -> None:
    some = _tokens(QUANTITY_WORDS["some"].all_words)
    all_ = _tokens(QUANTITY_WORDS["all"].all_words)
    assert not some & all_


def test_quantity_words_do_not_reuse_size_words() -> None:
    sizes = _tokens(w for c in SIZE_WORDS.values() for w in c.all_words)
    quantities = _tokens(w for c in QUANTITY_WORDS.values() for w in c.all_words)
    assert not sizes & quantities


def test_each_heldout_word_has_a_token_never_seen_in_training_text() -> None:
    training = _tokens(w for c in SYNONYM_CLASSES for w in c.words)
    for template in TEMPLATES:
        training |= _fixed_tokens(template)
    for word in HELDOUT_WORDS:
        assert set(word.split()) - training, word


def test_template_fixed_words_avoid_slot_vocabulary() -> None:
    """Fixed words never name a colour, size, shape, noun, quantity or held-out word."""
    function_words = {"a", "the", "of", "it", "its"}
    banned = _tokens(
        w for c in SYNONYM_CLASSES if c not in (PICK_VERBS, POUR_VERBS) for w in c.all_words
    )
    banned |= _tokens(HELDOUT_WORDS)
    banned -= function_words
    for template in TEMPLATES:
        allowed = {"all"} if template.quantities == ("all",) else set()  # "pour it all into"
        assert not _fixed_tokens(template) & (banned - allowed), template.text


def test_some_templates_never_contain_all_words_and_vice_versa() -> None:
    words = {
        q: _tokens(c.all_words) - {"a", "the", "of", "it", "its"} for q, c in QUANTITY_WORDS.items()
    }
    words["all"] |= {"all", "empty", "fill", "nothing"}
    for template in pour_templates("some"):
        assert not _fixed_tokens(template) & words["all"], template.text
    for template in pour_templates("all"):
        assert not _fixed_tokens(template) & words["some"], template.text


def test_at_least_30_distinct_structures_per_subtask() -> None:
    assert len(set(PICK_TEMPLATES)) == len(PICK_TEMPLATES) >= 30
    assert len(set(POUR_TEMPLATES)) == len(POUR_TEMPLATES)
    for quantity in ("some", "all"):
        assert len(pour_templates(quantity)) >= 30


def test_templates_use_the_slots_of_their_subtask() -> None:
    for template in PICK_TEMPLATES:
        assert template.slots.count("cup_phrase") == 1
        assert set(template.slots) <= {"verb", "cup_phrase"}
        assert template.quantities == ()
    for template in POUR_TEMPLATES:
        assert template.slots.count("bowl_phrase") == 1
        assert set(template.slots) <= {"verb", "quantity", "bowl_phrase", "cup_noun"}
        assert template.quantities
        if "quantity" not in template.slots:  # the quantity is in the fixed words
            assert template.quantities == ("all",) and "all" in _fixed_tokens(template)


def _longest(cls: SynonymClass) -> str:
    return max(cls.all_words, key=lambda w: len(w.split()))


def test_every_template_fits_the_word_limit_with_the_longest_adjective_phrase() -> None:
    size = max((c for c in SIZE_WORDS.values()), key=lambda c: len(_longest(c).split()))
    phrase = noun_phrase(
        "adjective",
        _longest(BOWL_NOUNS),
        size=_longest(size),
        color=_longest(COLOR_WORDS["red"]),
        shape=_longest(SHAPE_WORDS["square"]),
    )
    fills = {
        "verb": max(PICK_VERBS.all_words + POUR_VERBS.all_words, key=lambda w: len(w.split())),
        "quantity": max(
            (w for c in QUANTITY_WORDS.values() for w in c.all_words), key=lambda w: len(w.split())
        ),
        "cup_noun": _longest(CUP_NOUNS),
        "cup_phrase": noun_phrase(
            "relative", _longest(CUP_NOUNS), color=_longest(COLOR_WORDS["red"])
        ),
        "bowl_phrase": phrase,
    }
    for template in TEMPLATES:
        text = template.render(fills)
        assert len(text.split()) <= MAX_WORDS, text
        assert WORD_RE.match(text), text


def test_noun_phrases_put_size_before_color_before_shape() -> None:
    kw = {"size": "small", "color": "red", "shape": "square"}
    assert noun_phrase("adjective", "bowl", **kw) == "the small red square bowl"
    assert noun_phrase("relative", "bowl", **kw) == "the bowl that is small red and square"
    assert noun_phrase("shape_relative", "dish", **kw) == "the small red dish that is square"
    assert noun_phrase("relative", "cup", color="red") == "the cup that is red"
    assert noun_phrase("adjective", "bowl") == "the bowl"


def test_phrase_patterns_depend_on_the_features_named() -> None:
    assert phrase_patterns(False, False, False) == ("adjective",)
    assert phrase_patterns(False, True, False) == ("adjective", "relative")
    assert phrase_patterns(False, False, True) == ("adjective", "relative")
    assert phrase_patterns(True, False, True) == ("adjective", "relative", "shape_relative")
    with pytest.raises(InvalidInputError, match="shape_relative"):
        noun_phrase("shape_relative", "bowl", color="red")


def test_count_fills_equals_enumeration_and_respects_the_word_limit() -> None:
    template = Template("{verb} {quantity} into {bowl_phrase}", ("some",))
    fills = {
        "verb": ["pour", "tip"],
        "quantity": ["some", "a little bit"],
        "bowl_phrase": ["the bowl", "the very very very very very very big bowl"],
    }
    texts = set(render_all(template, fills, max_words=12))
    assert count_fills(template, fills, max_words=12) == len(texts) == 6
    assert "pour some into the very very very very very very big bowl" in texts
    assert "tip a little bit into the very very very very very very big bowl" not in texts


def test_template_render_needs_every_slot() -> None:
    with pytest.raises(InvalidInputError, match="verb"):
        PICK_TEMPLATES[0].render({"cup_phrase": "the cup"})
    with pytest.raises(ValueError, match="unknown slots"):
        Template("{verb} {target}")


def test_synonym_class_choose_uses_only_the_given_rng() -> None:
    rng = np.random.default_rng(3)
    draws = {PICK_VERBS.choose(rng) for _ in range(500)}
    assert draws == set(PICK_VERBS.words)
    assert PICK_VERBS.choose(rng, heldout=True) == PICK_VERBS.heldout
    a = [POUR_VERBS.choose(np.random.default_rng(5)) for _ in range(3)]
    assert len(set(a)) == 1


def test_lookup_errors_name_the_bad_value_and_the_options() -> None:
    with pytest.raises(InvalidInputError, match=r"'purple'.*'red'"):
        feature_words("color", "purple")
    with pytest.raises(InvalidInputError, match=r"'texture'.*'color'"):
        feature_words("texture", "rough")
    with pytest.raises(InvalidInputError, match=r"'most'.*'some', 'all'"):
        quantity_words("most")
    with pytest.raises(InvalidInputError, match=r"'half'.*'some', 'all'"):
        pour_templates("half")

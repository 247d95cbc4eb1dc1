"""Task descriptions: minimal features, sentence hygiene, held-out words, purity, count."""

from __future__ import annotations

import re
from collections.abc import Sequence

import numpy as np
import pytest

from lang.describe_cases import draws, objs, pick_owner, rng
from langpolicy.errors import InvalidInputError
from langpolicy.lang.describe import (
    FEATURE_SET_NAMES,
    count_reachable,
    describe_pick,
    describe_pour,
    feature_set_name,
    minimal_features,
    pick_fills,
    pour_fills,
)
from langpolicy.lang.templates import PICK_TEMPLATES, pour_templates, render_all
from langpolicy.lang.vocabulary import (
    COLOR_WORDS,
    HELDOUT_WORDS,
    QUANTITY_WORDS,
    SHAPE_WORDS,
    SIZE_WORDS,
)
from langpolicy.sim.objects import ObjectClass, object_class

WORD_RE = re.compile(r"^[a-z]+( [a-z]+)*$")


def contains(text: str, phrase: str) -> bool:
    return f" {phrase} " in f" {text} "


# --- minimal features ----------------------------------------------------------------------


def test_single_bowl_needs_no_feature() -> None:
    scene = objs("bowl-small-round-red", "cup-red", "cup-blue")
    assert minimal_features(scene, "bowl-small-round-red", rng()) == ()


def test_single_cup_needs_no_feature_even_among_bowls_of_other_colors() -> None:
    scene = objs("cup-red", "bowl-large-round-blue", "bowl-small-square-green")
    assert minimal_features(scene, "cup-red", rng()) == ()


def test_two_cups_are_told_apart_by_color() -> None:
    scene = objs("cup-red", "cup-green", "bowl-large-round-red")
    assert minimal_features(scene, "cup-red", rng()) == ("color",)


def test_bowls_differing_only_in_color_need_color() -> None:
    scene = objs("bowl-large-round-red", "bowl-large-round-blue", "cup-red")
    assert minimal_features(scene, "bowl-large-round-red", rng()) == ("color",)


def test_bowls_differing_only_in_size_or_shape_need_that_feature() -> None:
    scene = objs("bowl-large-round-red", "bowl-small-round-red")
    assert minimal_features(scene, "bowl-small-round-red", rng()) == ("size",)
    scene = objs("bowl-large-round-red", "bowl-large-square-red")
    assert minimal_features(scene, "bowl-large-square-red", rng()) == ("shape",)


def test_color_and_size_together_when_neither_alone_identifies() -> None:
    target = "bowl-small-round-red"
    scene = objs(target, "bowl-large-round-red", "bowl-small-round-blue", "bowl-large-square-blue")
    for seed in range(20):
        assert minimal_features(scene, target, rng(seed)) == ("color", "size")


def test_all_three_features_when_each_pair_is_ambiguous() -> None:
    target = "bowl-small-round-red"
    scene = objs(target, "bowl-large-round-red", "bowl-small-square-red", "bowl-small-round-blue")
    assert minimal_features(scene, target, rng()) == ("color", "size", "shape")


def test_ties_between_equally_small_sets_are_broken_at_random() -> None:
    scene = objs("bowl-small-round-red", "bowl-large-round-blue")
    picks = {minimal_features(scene, "bowl-small-round-red", rng(s)) for s in range(40)}
    assert picks == {("color",), ("size",)}
    scene = objs("bowl-small-round-red", "bowl-large-round-red", "bowl-small-square-blue")
    picks = {minimal_features(scene, "bowl-small-round-red", rng(s)) for s in range(60)}
    assert picks == {("color", "size"), ("size", "shape")}


def test_feature_set_names_cover_all_subsets_in_canonical_order() -> None:
    assert feature_set_name(()) == "none"
    assert feature_set_name(["shape", "color"]) == "C+F"
    assert feature_set_name(("color", "size", "shape")) == "C+S+F"
    assert set(FEATURE_SET_NAMES) == {
        feature_set_name(s)
        for s in [
            (),
            ("color",),
            ("size",),
            ("shape",),
            ("color", "size"),
            ("color", "shape"),
            ("size", "shape"),
            ("color", "size", "shape"),
        ]
    }
    with pytest.raises(InvalidInputError, match=r"'texture'.*'color'"):
        feature_set_name(["texture"])


def test_description_names_exactly_its_minimal_features() -> None:
    words = {
        "color": {w for c in COLOR_WORDS.values() for w in c.all_words},
        "size": {w for c in SIZE_WORDS.values() for w in c.all_words},
        "shape": {w for c in SHAPE_WORDS.values() for w in c.all_words},
    }
    letters = {"C": "color", "S": "size", "F": "shape"}
    for d in draws(seed=11, n=400, heldout=False) + draws(seed=12, n=200, heldout=True):
        named = set() if d.features == "none" else {letters[x] for x in d.features.split("+")}
        tokens = set(d.text.split())
        target = object_class(d.target).features()
        for feature, vocab in words.items():
            if feature in named:
                own = {"color": COLOR_WORDS, "size": SIZE_WORDS, "shape": SHAPE_WORDS}[feature]
                assert tokens & set(own[str(target[feature])].all_words), d
            else:
                assert not tokens & vocab, d


def test_description_features_match_the_scene() -> None:
    scene = objs("cup-red", "cup-blue", "bowl-large-round-red", "bowl-large-square-red")
    pick = describe_pick(scene, "cup-blue", rng(1))
    pour = describe_pour(scene, "bowl-large-square-red", "all", rng(1))
    assert (pick.target, pick.features, pick.quantity) == ("cup-blue", "C", None)
    assert (pour.target, pour.features, pour.quantity) == ("bowl-large-square-red", "F", "all")
    only = describe_pour(objs("bowl-small-round-pink"), "bowl-small-round-pink", "some", rng())
    assert only.features == "none" and only.quantity == "some"


# --- sentences ------------------------------------------------------------------------------


def test_sentences_are_short_lowercase_letters_and_spaces() -> None:
    for heldout in (False, True):
        for d in draws(seed=21, n=500, heldout=heldout):
            assert WORD_RE.match(d.text), d.text
            assert len(d.text.split()) <= 15, d.text


def test_one_scene_gives_many_distinct_sentences() -> None:
    scene = objs("cup-red", "cup-green", "bowl-small-round-red", "bowl-large-round-red")
    g = rng(4)
    picks = {describe_pick(scene, "cup-red", g).text for _ in range(500)}
    pours = {describe_pour(scene, "bowl-small-round-red", "some", g).text for _ in range(500)}
    assert len(picks) > 400 and len(pours) > 450


def test_many_structures_are_used_for_each_subtask() -> None:
    scene = objs("cup-red", "bowl-small-round-red")
    g = rng(5)
    picks = {describe_pick(scene, "cup-red", g).text for _ in range(3000)}
    assert len({pick_owner()[s] for s in picks}) == len(PICK_TEMPLATES)
    pours = {describe_pour(scene, "bowl-small-round-red", "all", g).text for _ in range(3000)}
    fills = pour_fills("all")
    slot_re = {k: "(" + "|".join(sorted(v)) + ")" for k, v in fills.items() if k != "bowl_phrase"}
    slot_re["bowl_phrase"] = "(the [a-z ]+)"
    structures = {
        t.text
        for t in pour_templates("all")
        for s in pours
        if re.fullmatch(t.text.format_map(slot_re), s)
    }
    assert len(structures) == len(pour_templates("all"))


def test_some_and_all_sentences_use_their_own_quantity_words() -> None:
    distinct = {
        q: {t for w in c.all_words for t in w.split()} - {"a", "the", "of", "it", "its"}
        for q, c in QUANTITY_WORDS.items()
    }
    for d in draws(seed=31, n=600, heldout=False):
        if d.quantity is None:
            continue
        other = "all" if d.quantity == "some" else "some"
        tokens = set(d.text.split())
        assert not tokens & distinct[other], d.text
        it_all = d.quantity == "all" and "all" in tokens
        assert tokens & distinct[d.quantity] or it_all, d.text


def test_no_heldout_word_appears_when_heldout_is_false() -> None:
    for d in draws(seed=41, n=1500, heldout=False):
        for word in HELDOUT_WORDS:
            assert not contains(d.text, word), (word, d.text)


def test_every_heldout_sentence_uses_a_heldout_word_and_all_of_them_appear() -> None:
    seen: set[str] = set()
    for d in draws(seed=51, n=1500, heldout=True):
        found = {w for w in HELDOUT_WORDS if contains(d.text, w)}
        assert found, d.text
        seen |= found
    assert seen == set(HELDOUT_WORDS)


def test_heldout_sentences_mix_heldout_and_training_words() -> None:
    """Each synonym class of a held-out sentence takes its held-out word with probability 1/2
    (at least one does): most such sentences keep a training word somewhere, and many have
    two or more held-out words. Holding out every slot, or only ever one, fails here."""
    from langpolicy.lang.vocabulary import SYNONYM_CLASSES

    found = draws(seed=51, n=600, heldout=True)
    mixed = sum(
        any(contains(d.text, w) for c in SYNONYM_CLASSES for w in c.words) for d in found
    ) / len(found)
    several = sum(sum(contains(d.text, w) for w in HELDOUT_WORDS) >= 2 for d in found) / len(found)
    assert 0.6 < mixed < 0.97, mixed  # 0.85 measured; every slot held out gives 0.04
    assert 0.3 < several < 0.8, several  # 0.56 measured; one slot only gives 0


def test_same_seed_gives_the_same_description() -> None:
    scene = objs("cup-red", "cup-green", "bowl-small-round-red", "bowl-large-square-blue")
    for seed in range(20):
        a = describe_pour(scene, "bowl-small-round-red", "all", rng(seed), heldout=seed % 2 == 0)
        b = describe_pour(scene, "bowl-small-round-red", "all", rng(seed), heldout=seed % 2 == 0)
        assert a == b
        assert describe_pick(scene, "cup-red", rng(seed)) == describe_pick(
            scene, "cup-red", rng(seed)
        )


def test_generator_leaves_global_random_state_alone() -> None:
    np.random.seed(123)
    expected = np.random.random()
    np.random.seed(123)
    scene = objs("cup-red", "cup-green", "bowl-small-round-red")
    describe_pick(scene, "cup-red", rng())
    describe_pour(scene, "bowl-small-round-red", "some", rng())
    assert np.random.random() == expected


# --- reachable descriptions -----------------------------------------------------------------


# --- bad inputs -------------------------------------------------------------------------------


SCENE: Sequence[ObjectClass] = objs("cup-red", "bowl-small-round-red")


def test_unknown_target_id_is_rejected_with_the_valid_ids() -> None:
    with pytest.raises(InvalidInputError, match=r"'cup-purple'.*'cup-red', 'cup-green'"):
        describe_pick(SCENE, "cup-purple", rng())
    with pytest.raises(InvalidInputError, match=r"'bowl-x'.*'bowl-large-round-red'"):
        describe_pour(SCENE, "bowl-x", "some", rng())


def test_target_missing_from_the_scene_is_rejected() -> None:
    with pytest.raises(InvalidInputError, match=r"'cup-blue' is not among.*'cup-red'"):
        describe_pick(SCENE, "cup-blue", rng())
    with pytest.raises(InvalidInputError, match=r"'bowl-large-round-red' is not among"):
        minimal_features(SCENE, "bowl-large-round-red", rng())


def test_target_of_the_wrong_kind_is_rejected() -> None:
    with pytest.raises(ValueError, match=r"'bowl-small-round-red' is a bowl.*'cup-red'"):
        describe_pick(SCENE, "bowl-small-round-red", rng())
    with pytest.raises(ValueError, match=r"'cup-red' is a cup.*'bowl-large-round-red'"):
        describe_pour(SCENE, "cup-red", "all", rng())


def test_bad_quantity_is_rejected_with_the_options() -> None:
    with pytest.raises(InvalidInputError, match=r"'half'.*'some', 'all'"):
        describe_pour(SCENE, "bowl-small-round-red", "half", rng())  # type: ignore[arg-type]


def test_duplicated_target_and_non_object_entries_are_rejected() -> None:
    with pytest.raises(InvalidInputError, match="appears 2 times"):
        describe_pick(objs("cup-red", "cup-red"), "cup-red", rng())
    with pytest.raises(InvalidInputError, match="ObjectClass"):
        describe_pick(["cup-red"], "cup-red", rng())  # type: ignore[list-item]


def test_error_messages_name_what_was_asked_and_what_there_is() -> None:
    with pytest.raises(InvalidInputError, match=r"^unknown feature 'weight'; valid: 'color', "):
        feature_set_name(["color", "weight"])
    with pytest.raises(InvalidInputError, match=r"^feature set \['color', 'color'\] repeats"):
        feature_set_name(["color", "color"])
    with pytest.raises(InvalidInputError, match=r"^unknown cup id 'cup-x'; valid: 'cup-red', "):
        describe_pick(SCENE, "cup-x", rng())
    with pytest.raises(InvalidInputError, match=r"^unknown quantity 'half'; valid: 'some', "):
        describe_pour(SCENE, "bowl-small-round-red", "half", rng())  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match=r"present: none$"):
        describe_pick([], "cup-red", rng())
    scene = objs("cup-red", "cup-green", "bowl-small-round-red")
    with pytest.raises(InvalidInputError, match=r"present: 'cup-red', 'cup-green', 'bowl-small"):
        describe_pick(scene, "cup-blue", rng())


def test_descriptions_leave_heldout_words_out_by_default() -> None:
    scene = objs("cup-red", "cup-green", "bowl-small-round-red", "bowl-large-square-red")
    g = rng(5)
    for _ in range(200):
        for d in (
            describe_pick(scene, "cup-green", g),
            describe_pour(scene, "bowl-large-square-red", "some", g),
        ):
            assert not [w for w in HELDOUT_WORDS if contains(d.text, w)], d.text


def test_heldout_fills_and_counts_take_every_heldout_word() -> None:
    from langpolicy.lang.vocabulary import BOWL_NOUNS, CUP_NOUNS, PICK_VERBS, POUR_VERBS

    fills = pick_fills(include_heldout=True)
    assert fills["verb"] == frozenset(PICK_VERBS.all_words)
    total = sum(len(list(render_all(t, fills))) for t in PICK_TEMPLATES)
    assert count_reachable("pick", include_heldout=True) == total > count_reachable("pick")
    for q in ("some", "all"):
        pour = pour_fills(q, include_heldout=True)
        assert pour["verb"] == frozenset(POUR_VERBS.all_words)
        assert pour["quantity"] == frozenset(QUANTITY_WORDS[q].all_words)
        assert pour["cup_noun"] == frozenset(CUP_NOUNS.all_words)
        assert pour["bowl_phrase"] > pour_fills(q)["bowl_phrase"]
        held = BOWL_NOUNS.heldout_words[0]
        assert any(contains(p, held) for p in pour["bowl_phrase"])
        assert not any(contains(p, held) for p in pour_fills(q)["bowl_phrase"])
    both = count_reachable("both", include_heldout=True)
    assert both == count_reachable("pick", True) + count_reachable("pour", True)
    with pytest.raises(InvalidInputError, match=r"^unknown task 'place'; valid: 'pick', 'pour'"):
        count_reachable("place")  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("scene", "target"),
    [
        (("bowl-small-round-red", "bowl-small-round-blue"), "bowl-small-round-red"),  # color
        (("bowl-small-round-red", "bowl-large-round-red"), "bowl-small-round-red"),  # size
        (("bowl-small-round-red", "bowl-small-square-red"), "bowl-small-round-red"),  # shape
    ],
)
def test_a_single_feature_is_said_both_before_the_noun_and_in_a_relative_clause(
    scene: tuple[str, ...], target: str
) -> None:
    g = rng(11)
    texts = [describe_pour(objs(*scene), target, "all", g).text for _ in range(300)]
    assert any(" that is " in t for t in texts)  # "the bowl that is red"
    assert any(" that is " not in t for t in texts)  # "the red bowl"


def test_shape_with_another_feature_may_follow_in_its_own_clause() -> None:
    scene = objs("bowl-small-round-red", "bowl-small-square-red", "bowl-large-round-red")
    g = rng(12)
    texts = [describe_pour(scene, "bowl-small-round-red", "all", g).text for _ in range(400)]
    from langpolicy.lang.vocabulary import BOWL_NOUNS

    # size + shape: "the small bowl that is round" besides "the small round bowl"
    shape_clause = {
        f"{s} {n} that is {r}"
        for s in SIZE_WORDS["small"].words
        for n in BOWL_NOUNS.words
        for r in SHAPE_WORDS["round"].words
    }
    assert any(any(c in t for c in shape_clause) for t in texts)
    assert any(" that is " not in t for t in texts)

"""Descriptions that fit nothing, or several objects: checked against the scene by an
independent reading of the words (which feature words the sentence contains)."""

from __future__ import annotations

import numpy as np

from langpolicy.lang.describe import describe_ambiguous, describe_no_match
from langpolicy.lang.vocabulary import COLOR_WORDS, SHAPE_WORDS, SIZE_WORDS
from langpolicy.sim.objects import BOWL_CLASSES, CUP_CLASSES, ObjectClass, object_class


def named(text: str) -> dict[str, str]:
    """The feature values whose words occur in `text` (every word of every class)."""
    words = set(text.split())
    out = {}
    for feature, table in (("color", COLOR_WORDS), ("size", SIZE_WORDS), ("shape", SHAPE_WORDS)):
        for value, cls in table.items():
            if words & set(cls.all_words):
                out[feature] = value
    return out


def fitting(text: str, objects: list[ObjectClass], kind: str) -> list[str]:
    said = named(text)
    return [
        o.id
        for o in objects
        if o.kind == kind and all(o.features()[f] == v for f, v in said.items())
    ]


def scenes(rng: np.random.Generator, n: int) -> list[list[ObjectClass]]:
    out = []
    for _ in range(n):
        cups = rng.choice(len(CUP_CLASSES), size=int(rng.integers(1, 3)), replace=False)
        bowls = rng.choice(len(BOWL_CLASSES), size=int(rng.integers(1, 5)), replace=False)
        out.append([CUP_CLASSES[i] for i in cups] + [BOWL_CLASSES[i] for i in bowls])
    return out


def test_a_no_match_description_fits_no_object_of_its_kind() -> None:
    rng = np.random.default_rng(3)
    for objects in scenes(rng, 150):
        for kind in ("cup", "bowl"):
            d = describe_no_match(objects, kind, rng, "some", heldout=bool(rng.integers(2)))
            if d is None:
                assert kind == "cup" and len([o for o in objects if o.kind == "cup"]) == 3
                continue
            assert d.status == "no_match" and d.matches == ()
            assert fitting(d.text, objects, kind) == [], (d.text, [o.id for o in objects])


def test_an_ambiguous_description_fits_exactly_its_matches_and_at_least_two() -> None:
    rng = np.random.default_rng(4)
    made = 0
    for objects in scenes(rng, 150):
        for kind in ("cup", "bowl"):
            d = describe_ambiguous(objects, kind, rng, "all", heldout=bool(rng.integers(2)))
            mine = [o for o in objects if o.kind == kind]
            if d is None:
                continue
            made += 1
            assert len(d.matches) >= 2
            assert sorted(fitting(d.text, objects, kind)) == sorted(d.matches), d.text
            assert len(mine) >= 2
    assert made > 50


def test_one_object_of_a_kind_is_never_ambiguous() -> None:
    objects = [object_class("cup-red"), object_class("bowl-small-round-red")]
    rng = np.random.default_rng(0)
    assert describe_ambiguous(objects, "cup", rng) is None
    assert describe_ambiguous(objects, "bowl", rng) is None
    two = [*objects, object_class("cup-blue")]
    d = describe_ambiguous(two, "cup", rng)
    assert d is not None and set(d.matches) == {"cup-red", "cup-blue"}
    assert named(d.text) == {}  # "the cup": no colour can fit both


def test_every_cup_on_the_table_leaves_no_cup_to_miss() -> None:
    objects = [*CUP_CLASSES, object_class("bowl-large-round-blue")]
    assert describe_no_match(objects, "cup", np.random.default_rng(0)) is None

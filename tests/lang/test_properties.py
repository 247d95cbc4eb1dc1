"""Rules of the tokenizer and the sentence generator that hold for every input (hypothesis)."""

from __future__ import annotations

import string
import warnings

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from langpolicy.lang.describe import FEATURE_SET_NAMES, describe_pick, describe_pour
from langpolicy.lang.tokenize import tokenize
from langpolicy.lang.vocabulary import FEATURE_WORDS, HELDOUT_WORDS, QUANTITY_WORDS
from langpolicy.sim.objects import OBJECT_CLASSES, ObjectClass

PROPERTY = settings(max_examples=80, deadline=None, derandomize=True, database=None)

texts = st.text(
    alphabet=st.sampled_from(string.ascii_letters + string.digits + " .,!?-'éÜß\t\n"),
    max_size=60,
)


@PROPERTY
@given(texts)
def test_tokens_are_lowercase_ascii_words_and_tokenizing_twice_changes_nothing(
    text: str,
) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        words = tokenize(text, max_words=100)
    assert all(w and set(w) <= set(string.ascii_lowercase) for w in words)
    assert tokenize(" ".join(words), max_words=100) == words
    # an independent reading: runs of ASCII letters, with non-ASCII letters removed first
    kept = "".join(c for c in text if c.isascii() or not c.isalpha())
    runs = "".join(c.lower() if c.isascii() and c.isalpha() else " " for c in kept).split()
    assert words == runs


@PROPERTY
@given(texts, st.integers(1, 6))
def test_at_most_max_words_and_they_are_the_first_ones(text: str, max_words: int) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        every = tokenize(text, max_words=100)
        kept = tokenize(text, max_words=max_words)
    assert kept == every[:max_words]


scenes = st.lists(st.sampled_from(OBJECT_CLASSES), min_size=1, max_size=7, unique=True)


def _contains(text: str, phrase: str) -> bool:
    return f" {phrase} " in f" {text} "


def _resolve(text: str, objects: list[ObjectClass], kind: str) -> list[str]:
    """The objects of `kind` whose features agree with every feature word in `text` (every
    synonym, held-out ones included): an independent reading of the sentence."""
    named: dict[str, set[str]] = {}
    for feature, values in FEATURE_WORDS.items():
        for value, cls in values.items():
            if any(_contains(text, w) for w in cls.all_words):
                named.setdefault(feature, set()).add(value)
    return [
        o.id
        for o in objects
        if o.kind == kind and all(o.features()[f] in vs for f, vs in named.items())
    ]


@PROPERTY
@given(scenes, st.integers(0, 2**32 - 1), st.booleans(), st.sampled_from(["some", "all"]))
def test_every_description_resolves_to_its_target_alone(
    objects: list[ObjectClass], seed: int, heldout: bool, quantity: str
) -> None:
    rng = np.random.default_rng(seed)
    for o in objects:
        if o.kind == "cup":
            d = describe_pick(objects, o.id, rng, heldout)
        else:
            d = describe_pour(objects, o.id, quantity, rng, heldout)  # type: ignore[arg-type]
        assert d.target == o.id
        assert _resolve(d.text, objects, o.kind) == [o.id], d.text
        found = [w for w in HELDOUT_WORDS if _contains(d.text, w)]
        assert bool(found) is heldout, (d.text, found)  # training sentences: none at all


def _says_quantity(text: str, quantity: str) -> bool:
    """A word of the quantity's class is in the sentence ("all" may also be template text)."""
    words = QUANTITY_WORDS[quantity].all_words
    return any(_contains(text, w) for w in words) or (quantity == "all" and "all" in text.split())


@PROPERTY
@given(
    scenes,
    st.integers(0, 2**32 - 1),
    st.sampled_from(["cup", "bowl"]),
    st.booleans(),
    st.sampled_from(["some", "all"]),
)
def test_unresolvable_descriptions_fit_no_object_or_several(
    objects: list[ObjectClass], seed: int, kind: str, heldout: bool, quantity: str
) -> None:
    from langpolicy.lang.describe import describe_ambiguous, describe_no_match
    from langpolicy.sim.objects import BOWL_CLASSES, CUP_CLASSES

    rng = np.random.default_rng(seed)
    of_kind = [o for o in objects if o.kind == kind]
    d = describe_no_match(objects, kind, rng, quantity, heldout)  # type: ignore[arg-type]
    every_class_present = len(of_kind) == len(CUP_CLASSES if kind == "cup" else BOWL_CLASSES)
    assert (d is None) is every_class_present
    if d is not None:
        assert (d.status, d.kind, d.matches) == ("no_match", kind, ())
        assert _resolve(d.text, objects, kind) == [], d.text  # names an absent object
        assert d.quantity == (quantity if kind == "bowl" else None)
        assert d.features in FEATURE_SET_NAMES
        assert bool([w for w in HELDOUT_WORDS if _contains(d.text, w)]) is heldout
        assert kind == "cup" or _says_quantity(d.text, quantity)
    a = describe_ambiguous(objects, kind, rng, quantity, heldout)  # type: ignore[arg-type]
    assert (a is None) is (len(of_kind) < 2)  # two objects of a kind share "the cup"/"the bowl"
    if a is not None:
        assert (a.status, a.kind) == ("ambiguous", kind) and len(a.matches) >= 2
        assert list(a.matches) == _resolve(a.text, objects, kind), a.text  # in scene order
        assert a.quantity == (quantity if kind == "bowl" else None)
        assert a.features in FEATURE_SET_NAMES
        assert bool([w for w in HELDOUT_WORDS if _contains(a.text, w)]) is heldout
        assert kind == "cup" or _says_quantity(a.text, quantity)

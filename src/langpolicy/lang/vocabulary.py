"""Synonym classes of the language generator, each with one held-out word kept apart."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Final

import numpy as np

from langpolicy.constants import BOWL_COLORS, BOWL_SHAPES, BOWL_SIZES, CUP_COLORS, QUANTITIES
from langpolicy.errors import unknown


@dataclass(frozen=True)
class SynonymClass:
    """Interchangeable words (or short phrases) for one meaning.

    `words` may appear in training sentences; `heldout` (and `more_heldout`) never do: they
    are kept for the generalization split (sentences built with ``heldout=True``).
    """

    name: str
    words: tuple[str, ...]
    heldout: str
    more_heldout: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not self.words:
            raise ValueError(f"synonym class {self.name!r} has no training words")
        for word in self.heldout_words:
            if word in self.words:
                raise ValueError(f"held-out word {word!r} of {self.name!r} is also a training word")

    @property
    def heldout_words(self) -> tuple[str, ...]:
        """The held-out word followed by the further held-out words."""
        return (self.heldout, *self.more_heldout)

    @property
    def all_words(self) -> tuple[str, ...]:
        """Training words followed by the held-out words."""
        return (*self.words, *self.heldout_words)

    def choose(self, rng: np.random.Generator, heldout: bool = False) -> str:
        """A held-out word if `heldout`, else a training word drawn uniformly with `rng`.

        A class with one held-out word draws nothing for it, so the sentences of the
        classes that have one stay as they were before `more_heldout` existed."""
        if heldout:
            if not self.more_heldout:
                return self.heldout
            options = self.heldout_words
            return options[int(rng.integers(len(options)))]
        return self.words[int(rng.integers(len(self.words)))]


# --- verbs -------------------------------------------------------------------
# Single words only, so every verb also works as "<verb> it" and "<verb> the cup".
PICK_VERBS: Final[SynonymClass] = SynonymClass(
    "pick verb",
    (
        "grab",
        "grasp",
        "lift",
        "take",
        "raise",
        "get",
        "fetch",
        "seize",
        "collect",
        "retrieve",
        "grip",
        "hoist",
    ),
    "snatch",
)
POUR_VERBS: Final[SynonymClass] = SynonymClass(
    "pour verb",
    ("pour", "dump", "tip", "transfer", "spill", "shake", "put", "drop"),
    "decant",
)

# --- nouns -------------------------------------------------------------------
CUP_NOUNS: Final[SynonymClass] = SynonymClass(
    "cup noun", ("cup", "mug", "beaker", "tumbler", "glass"), "teacup"
)
BOWL_NOUNS: Final[SynonymClass] = SynonymClass(
    "bowl noun", ("bowl", "dish", "container", "basin", "tub"), "vessel"
)

# --- visual features ---------------------------------------------------------
COLOR_WORDS: Final[Mapping[str, SynonymClass]] = MappingProxyType(
    {
        "red": SynonymClass("red", ("red", "crimson", "scarlet", "ruby", "cherry"), "maroon"),
        "green": SynonymClass("green", ("green", "emerald", "lime", "jade", "leafy"), "olive"),
        "blue": SynonymClass("blue", ("blue", "navy", "azure", "sapphire", "cobalt"), "indigo"),
        "yellow": SynonymClass("yellow", ("yellow", "golden", "lemon", "mustard"), "canary"),
        "pink": SynonymClass("pink", ("pink", "rose", "magenta", "fuchsia"), "salmon"),
    }
)
SIZE_WORDS: Final[Mapping[str, SynonymClass]] = MappingProxyType(
    {
        "large": SynonymClass(
            "large", ("large", "big", "huge", "giant", "bigger", "larger"), "enormous"
        ),
        "small": SynonymClass(
            "small", ("small", "tiny", "mini", "compact", "smaller", "petite"), "miniature"
        ),
    }
)
SHAPE_WORDS: Final[Mapping[str, SynonymClass]] = MappingProxyType(
    {
        "round": SynonymClass("round", ("round", "circular", "rounded"), "cylindrical"),
        "square": SynonymClass("square", ("square", "squared", "boxy", "angular"), "rectangular"),
    }
)
FEATURE_WORDS: Final[Mapping[str, Mapping[str, SynonymClass]]] = MappingProxyType(
    {"color": COLOR_WORDS, "size": SIZE_WORDS, "shape": SHAPE_WORDS}
)
"""Feature name -> feature value -> synonym class."""

# --- quantities --------------------------------------------------------------
# Noun phrases that fit "pour <q> into ...", "fill ... with <q>" and "... should receive <q>".
# The two classes share no word, so a quantity is never ambiguous.
QUANTITY_WORDS: Final[Mapping[str, SynonymClass]] = MappingProxyType(
    {
        "some": SynonymClass(
            "some",
            ("some", "a little", "a bit", "a little bit", "a portion", "a pinch"),
            "a dash",
            ("a splash", "a fraction"),
        ),
        "all": SynonymClass(
            "all",
            (
                "everything",
                "all of it",
                "all the contents",
                "the entire contents",
                "the whole lot",
                "every last grain",
            ),
            "all its contents",
            ("the full amount", "the complete load"),
        ),
    }
)

SYNONYM_CLASSES: Final[tuple[SynonymClass, ...]] = (
    PICK_VERBS,
    POUR_VERBS,
    CUP_NOUNS,
    BOWL_NOUNS,
    *COLOR_WORDS.values(),
    *SIZE_WORDS.values(),
    *SHAPE_WORDS.values(),
    *QUANTITY_WORDS.values(),
)
HELDOUT_WORDS: Final[tuple[str, ...]] = tuple(w for c in SYNONYM_CLASSES for w in c.heldout_words)
"""The held-out words (or phrases) of every synonym class."""


def feature_words(feature: str, value: str) -> SynonymClass:
    """The synonym class naming `value` of `feature` (e.g. ``("color", "red")``)."""
    try:
        by_value = FEATURE_WORDS[feature]
    except KeyError:
        raise unknown("feature", feature, FEATURE_WORDS) from None
    try:
        return by_value[value]
    except KeyError:
        raise unknown(f"{feature} value", value, by_value) from None


def quantity_words(quantity: str) -> SynonymClass:
    """The synonym class of a quantity ('some' or 'all')."""
    try:
        return QUANTITY_WORDS[quantity]
    except (KeyError, TypeError):
        raise unknown("quantity", quantity, QUANTITIES) from None


def _check_coverage() -> None:
    checks = (
        (CUP_COLORS, "color"),
        (BOWL_COLORS, "color"),
        (BOWL_SIZES, "size"),
        (BOWL_SHAPES, "shape"),
    )
    for values, feature in checks:
        missing = set(values) - set(FEATURE_WORDS[feature])
        if missing:
            raise AssertionError(f"no {feature} words for {sorted(missing)}")
    if set(QUANTITIES) != set(QUANTITY_WORDS):
        raise AssertionError("quantity classes do not match constants.QUANTITIES")


_check_coverage()

"""The words of the parser's corpus beyond the generator's (`lang.slots`): colours and
objects no tabletop holds, the parser-only synonyms, the words kept for choosing a parser,
where an object stands, and how a sentence excludes a feature. Held-out words stay held out
(the last word of each `SynonymClass`); the validation words are in neither split."""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Final

from langpolicy.lang.vocabulary import SynonymClass

# --- words only the parser's corpus uses ----------------------------------------------------
OTHER_COLORS: Final[SynonymClass] = SynonymClass(
    "other color", ("black", "white", "grey", "gray", "brown", "orange", "purple"), "silver"
)
"""Basic colour terms (Berlin and Kay's eleven) that no tabletop object has; held out: a
colour term beyond them."""
OTHER_NOUNS: Final[SynonymClass] = SynonymClass(
    "other object",
    ("bottle", "spoon", "fork", "knife", "book", "phone", "banana", "apple", "block", "box"),
    "sponge",
    ("candle", "stapler", "tray", "ladle"),
)
"""Things that are neither a cup nor a bowl. A longer list (52 nouns, 2026-12-22) taught the
parser to refuse "the plate", but also to take the held-out bowl noun "vessel" for another
object (docs/grounding.md, "Things that are neither a cup nor a bowl"), so the list stays
short and the held-out nouns measure what the parser makes of new ones."""
ANY_NOUNS: Final[tuple[str, ...]] = ("one", "thing", "object", "item")
"""Nouns that leave the kind open ("the red one")."""

PARSER_WORDS: Final[Mapping[str, tuple[str, ...]]] = MappingProxyType(
    {
        "pick verb": ("pick up", "hold", "carry", "nab", "lift up"),
        "pour verb": ("put", "tip out", "pour out", "let fall"),
        "cup": ("coffee cup", "drinking glass", "cups"),
        "bowl": ("bin", "receptacle", "bowls"),
        "red": ("reddish", "red colored", "bright red", "dark red", "tomato", "blood red"),
        "green": ("greenish", "green colored", "dark green", "forest green", "mint", "grass green"),
        "blue": ("bluish", "blue colored", "light blue", "sky blue", "dark blue", "royal blue"),
        "yellow": ("yellowish", "gold", "yellow colored", "amber", "sunny", "banana yellow"),
        "pink": ("pinkish", "hot pink", "pink colored", "light pink", "baby pink", "bubblegum"),
        "large": ("largest", "biggest", "wide", "great big"),
        "small": ("little", "smallest", "tiny little", "teeny"),
        "round": ("circle shaped", "round shaped", "curved"),
        "square": ("square shaped", "four sided", "cornered"),
        "some": (
            "part of it",
            "some of it",
            "some of the contents",
            "a small amount",
            "a little of it",
            "a few",
            "half",
            "half of it",
            "a small portion",
            "a tiny bit",
            "not all of it",
            "a few of the balls",
            "some of the beads",
            "a bit of it",
            "less than half",
            "no more than half",
            "not everything",
            "not the whole thing",
            "some but not all",
            "some, not all,",
            "most of it",
            "almost all of it",
            "nearly everything",
            "a third",
            "a quarter",
            "one third",
            "a fifth",
        ),
        "all": (
            "it all",
            "the whole cup",
            "the whole thing",
            "every bit",
            "all of the contents",
            "the full cup",
            "everything inside",
            "the lot",
            "all the balls",
            "all of the beads",
            "everything in it",
            "everything, leaving nothing",
            "the rest",
            "the rest of it",
            "the remainder",
            "whatever is left",
            "all that is left",
        ),
    }
)
"""Extra training words for the parser, by synonym-class or value name."""
VALIDATION_WORDS: Final[Mapping[str, tuple[str, ...]]] = MappingProxyType(
    {
        "cup noun": ("goblet", "flask"),
        "bowl noun": ("pot", "trough"),
        "other object": ("pen", "cloth", "saucer", "remote"),
        "large": ("massive", "oversized"),
        "small": ("wee", "undersized"),
        "round": ("oval", "ring shaped"),
        "square": ("cubic", "box shaped"),
        "some": ("a smidgen", "a drop", "a tad"),
        "all": ("the total contents", "every drop", "the whole amount", "what remains"),
    }
)
"""Words for selecting a parser, by synonym-class or value name: never in its training
corpus, never among the held-out words. Classes without any (the colours, read by the
colour survey when unknown; the verbs, which fill no slot) keep their training words."""

POSITION_WORDS: Final[Mapping[str, SynonymClass]] = MappingProxyType(
    {
        "left": SynonymClass(
            "left",
            (
                "left",
                "leftmost",
                "on the left",
                "to the left",
                "on the left side",
                "at the left",
                "on the very left",
                "all the way to the left",
                "on the extreme left",
            ),
            "on the far left",
        ),
        "right": SynonymClass(
            "right",
            (
                "right",
                "rightmost",
                "on the right",
                "to the right",
                "on the right side",
                "on the very right",
                "all the way to the right",
                "on the extreme right",
            ),
            "on the far right",
        ),
        "middle": SynonymClass(
            "middle",
            ("middle", "center", "centre", "in the middle", "in the center", "in the centre"),
            "central",
        ),
    }
)
"""Where the object stands, as a prefix adjective ("the left cup") or a phrase after the
noun ("the cup on the left"): a phrase of several words follows the noun, one word
precedes it. People strengthen the phrase ("on the very left", "all the way to the
left"); the held-out phrases do so with a word the corpus never has ("far")."""
POSITION_VALIDATION: Final[Mapping[str, tuple[str, ...]]] = MappingProxyType(
    {"left": ("at the left end",), "right": ("at the right end",), "middle": ("in between",)}
)

NEGATION: Final[SynonymClass] = SynonymClass(
    "negation",
    (
        "the {noun} that is not {word}",
        "the {noun} that isn't {word}",
        "the {noun} which is not {word}",
        "the {noun} that's not {word}",
        "a {noun} that is not {word}",
        "the {noun}, not the {word} one",
        "any {noun} but the {word} one",
        "the {noun} other than the {word} one",
        "a {noun} other than the {word} one",
        "the {noun} that is not the {word} one",
        "any {noun} besides the {word} one",
        "a {noun} excluding the {word} one",
        "any {noun} aside from the {word} one",
        "a {noun} rather than the {word} one",
        "the other {noun}, not the {word} one",
        "a {noun}, just not the {word} one",
        "a {noun} but not the {word} one",
        "anything but the {word} {noun}",
        "a {noun} that is anything but {word}",
        "the {noun} instead of the {word} one",
        "not the {word} {noun} but the other one",
        "whichever {noun} is not {word}",
        "the non-{word} {noun}",
    ),
    "any {noun} except the {word} one",
)
"""How a sentence excludes one feature's value ("the cup that is not green"): phrase
patterns with the noun and the value's word. Held out: "except"."""
NEGATION_VALIDATION: Final[tuple[str, ...]] = ("any {noun} apart from the {word} one",)

LANDMARK_RELATIONS: Final[SynonymClass] = SynonymClass(
    "landmark relation",
    ("next to", "beside", "near", "close to", "in front of", "behind", "nearest to"),
    "adjacent to",
)
LANDMARK_VALIDATION: Final[tuple[str, ...]] = ("alongside",)
"""How a sentence places its object by another one ("the cup next to the red bowl"). The
other object's words are not the object's: its colour or size fills no slot."""

"""What a sentence says about its object and amount, as slots; a labelled corpus to learn them.

A user's sentence constrains the object it refers to by up to six slots (kind, color,
size, shape, where it stands among the others: position, and which feature it excludes:
negated) and, for a pour, says how much (quantity, "none" when it says no amount). Every
slot has the values the tabletop can show, plus "none" (the sentence does not say) and,
for color and kind, "other" (it names something the tabletop never holds: a purple cup,
a spoon). Matching
the slots against the objects on the table is exact logic (`langpolicy.grounding`); only
reading them from free words is learned, from the corpus `sample_reference` draws.

The corpus uses the generator's sentence structures and synonym classes, and the words the
policy's own generator must avoid because its bag-of-words reading would confuse them
("a small amount" shares "small" with the size words, "part of it" shares "of it" with
"all of it"). The parser reads words in context (MiniLM), so for it they are plain
training words. Held-out words stay held out: ``heldout=False`` never uses one. A third set,
`VALIDATION_WORDS`, is in neither: it is for choosing among parsers (which encoder layer)
without looking at the held-out words. The word lists are in `lang.slot_words`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Final, Literal

import numpy as np

from langpolicy.constants import BOWL_COLORS, CUP_COLORS
from langpolicy.errors import InvalidInputError, unknown
from langpolicy.lang.slot_words import (
    ANY_NOUNS,
    LANDMARK_RELATIONS,
    LANDMARK_VALIDATION,
    NEGATION,
    NEGATION_VALIDATION,
    OTHER_COLORS,
    OTHER_NOUNS,
    PARSER_WORDS,
    POSITION_VALIDATION,
    POSITION_WORDS,
    VALIDATION_WORDS,
)
from langpolicy.lang.templates import (
    PICK_TEMPLATES,
    PhrasePattern,
    Template,
    noun_phrase,
    pour_templates,
)
from langpolicy.lang.vocabulary import (
    BOWL_NOUNS,
    COLOR_WORDS,
    CUP_NOUNS,
    PICK_VERBS,
    POUR_VERBS,
    QUANTITY_WORDS,
    SHAPE_WORDS,
    SIZE_WORDS,
    SynonymClass,
)

Subtask = Literal["pick", "pour"]
SUBTASKS: Final[tuple[str, ...]] = ("pick", "pour")

SLOT_VALUES: Final[Mapping[str, tuple[str, ...]]] = MappingProxyType(
    {
        "kind": ("cup", "bowl", "other", "none"),
        "color": (*dict.fromkeys((*CUP_COLORS, *BOWL_COLORS)), "other", "none"),
        "size": ("large", "small", "none"),
        "shape": ("round", "square", "none"),
        "quantity": ("some", "all", "none"),
        "position": ("left", "right", "middle", "none"),
        "negated": ("color", "size", "shape", "none"),
    }
)
"""Slot -> its values; "none": the sentence does not say; "other": it names a value that no
object of the tabletop has. "position" is relative: the leftmost, rightmost or an inner
one of the objects the rest of the sentence fits, left and right as the camera sees them
(`grounding.resolve`). "negated" names the feature the sentence excludes ("the cup that is
not green": color; its color slot then holds the value named, green)."""
SLOTS: Final[tuple[str, ...]] = tuple(SLOT_VALUES)

P_NEGATION: Final[float] = 0.12
"""The share of references (of a cup or a bowl, with a tabletop feature named) that exclude
it instead."""
HELD_CUP_COLOR: Final[float] = 0.5
"""In a pour sentence that names the cup being poured ("from the red mug"), the share that
gives its colour too: the colour slot is still the bowl's."""
P_LANDMARK: Final[float] = 0.08
"""The share of references (that say no position and exclude nothing) that place their
object by another ("the cup next to the red bowl"); the slots stay the object's own, so
with two cups the robot asks which rather than taking the red one."""

EXTRA_PICK: Final[tuple[Template, ...]] = tuple(
    Template(t)
    for t in (
        "{cup_phrase} please",
        "i want {cup_phrase}",
        "hand me {cup_phrase}",
        "{verb} {cup_phrase} for me",
        "can you please {verb} {cup_phrase}",
        "go and {verb} {cup_phrase}",
        "find {cup_phrase} and {verb} it",
        "{verb} {cup_phrase} off the table",
        "could you {verb} {cup_phrase} for me please",
        "{verb} {cup_phrase} right away",
        "right now i need you to {verb} {cup_phrase}",
    )
)
"""The last two use "right" in another sense than a position, as people do."""
EXTRA_POUR_ALL: Final[tuple[Template, ...]] = tuple(
    Template(t, ("all",))
    for t in (
        "empty the {cup_noun} into {bowl_phrase}",
        "empty it into {bowl_phrase}",
        "empty it in {bowl_phrase}",
        "{verb} {quantity} into {bowl_phrase} until nothing is left",
        "{verb} what is left into {bowl_phrase}",
        "{verb} into {bowl_phrase} until the {cup_noun} is empty",
        "{verb} into {bowl_phrase} and leave nothing in the {cup_noun}",
        "{verb} into {bowl_phrase} and keep none",
        "{verb} into {bowl_phrase} and do not keep any",
        "{verb} into {bowl_phrase} and don't leave any behind",
        "{verb} it completely into {bowl_phrase}",
        "{verb} it fully into {bowl_phrase}",
        "{verb} the {cup_noun} out completely into {bowl_phrase}",
        "{verb} the contents entirely into {bowl_phrase}",
        "{verb} into {bowl_phrase} completely",
        "fully empty the {cup_noun} into {bowl_phrase}",
    )
)
"""Structures whose words say "all" by themselves ("empty the cup"), the last five in a
clause after the bowl ("... until the cup is empty")."""
EXTRA_POUR_SOME: Final[tuple[Template, ...]] = tuple(
    Template(t, ("some",))
    for t in (
        "{verb} into {bowl_phrase} and keep the rest",
        "{verb} into {bowl_phrase} but keep the rest in the {cup_noun}",
        "{verb} into {bowl_phrase} and leave the rest in the {cup_noun}",
        "{verb} into {bowl_phrase} but leave some in the {cup_noun}",
        "{verb} into {bowl_phrase} but not everything",
        "{verb} into {bowl_phrase} but not all of it",
        "{verb} into {bowl_phrase} but do not empty the {cup_noun}",
        "{verb} into {bowl_phrase} but don't empty it",
        "{verb} into {bowl_phrase} without emptying the {cup_noun}",
        "{verb} {quantity} into {bowl_phrase}, not too much",
        "{verb} {quantity} into {bowl_phrase} but not too much",
        "{verb} into {bowl_phrase}, but not too much",
        "{verb} into {bowl_phrase} and do not overdo it",
    )
)
"""Structures whose words say "some" in a clause after the bowl ("pour into the red bowl
and keep the rest", "pour a little into the red bowl, not too much"): the amount is the
clause's, and its "not" negates the amount, not a feature of the bowl."""
NO_AMOUNT_POUR: Final[tuple[Template, ...]] = tuple(
    Template(t)
    for t in (
        "{verb} it into {bowl_phrase}",
        "{verb} the {cup_noun} into {bowl_phrase}",
        "now {verb} it in {bowl_phrase}",
        "{verb} into {bowl_phrase}",
        "tilt the {cup_noun} over {bowl_phrase}",
    )
)
"""Pours that say no amount ("pour it into the red bowl"): quantity "none", which the
grounder reads as the whole cup (`grounding.resolve`)."""
P_NO_AMOUNT: Final[float] = 0.08
"""The share of pour references that say no amount."""
EXTRA_POUR: Final[tuple[Template, ...]] = tuple(
    Template(t, ("some", "all"))
    for t in (
        "put {quantity} in {bowl_phrase}",
        "{bowl_phrase} gets {quantity}",
        "{verb} {quantity} over {bowl_phrase}",
        "now {verb} {quantity} in {bowl_phrase} please",
        "i want {quantity} in {bowl_phrase}",
        "{verb} {quantity} into {bowl_phrase} right now",
        "tip the {cup_noun} and {verb} {quantity} into {bowl_phrase}",
        "take the {cup_noun} and {verb} {quantity} into {bowl_phrase}",
        "tilt the {cup_noun} over {bowl_phrase} and {verb} {quantity}",
        "{verb} {quantity} out of the {cup_noun} into {bowl_phrase}",
    )
)
"""The last four name the cup being poured, as some of the generator's structures do (and,
half the time, its colour: `HELD_CUP_COLOR`), before or after the bowl: the slots are still
the bowl's."""


@dataclass(frozen=True)
class Reference:
    """A sentence and the slot values it states (a labelled example for the parser)."""

    text: str
    subtask: str
    labels: Mapping[str, str]


def _draw(rng: np.random.Generator, options: tuple[str, ...]) -> str:
    return options[int(rng.integers(len(options)))]


Split = Literal["train", "validation", "heldout"]


def _words(cls: SynonymClass, extra: tuple[str, ...], split: Split) -> tuple[str, ...]:
    """The words of `cls` (with the parser's `extra` training words) for `split`."""
    if split == "heldout":
        return cls.heldout_words
    training = (*cls.words, *extra)
    if split == "validation":
        return VALIDATION_WORDS.get(cls.name, training)
    return training


def _value_words(feature: str, value: str, split: Split) -> tuple[str, ...]:
    if value == "other":
        return _words(OTHER_COLORS, (), split)
    table = {"color": COLOR_WORDS, "size": SIZE_WORDS, "shape": SHAPE_WORDS}[feature]
    return _words(table[value], PARSER_WORDS.get(value, ()), split)


def _noun_words(kind: str, split: Split) -> tuple[str, ...]:
    if kind == "none":
        return ANY_NOUNS
    if kind == "other":
        return _words(OTHER_NOUNS, (), split)
    cls = CUP_NOUNS if kind == "cup" else BOWL_NOUNS
    return _words(cls, PARSER_WORDS[kind], split)


def _choose_kind(rng: np.random.Generator, subtask: str) -> str:
    own, other = ("cup", "bowl") if subtask == "pick" else ("bowl", "cup")
    r = rng.random()
    return own if r < 0.72 else "none" if r < 0.86 else other if r < 0.93 else "other"


def sample_reference(
    rng: np.random.Generator, subtask: Subtask, heldout: bool = False, validation: bool = False
) -> Reference:
    """One labelled sentence for `subtask`, every draw from `rng`.

    The slots are drawn first (kind, each feature present or not, its value, the quantity),
    then words for them; ``heldout=True`` draws the held-out word of every slot that has
    one (at least one per sentence, unless every slot is "none"); ``validation=True`` draws
    `VALIDATION_WORDS` in the same way instead."""
    if subtask not in SUBTASKS:
        raise unknown("sub-task", subtask, SUBTASKS)
    if heldout and validation:
        raise InvalidInputError("a reference draws held-out or validation words, not both")
    split: Split = "heldout" if heldout else "validation" if validation else "train"
    kind = _choose_kind(rng, subtask)
    labels = {"kind": kind, "color": "none", "size": "none", "shape": "none"}
    p_feature = 0.5 if kind != "cup" else 0.25
    colors = SLOT_VALUES["color"][:-2]
    named = kind == "cup" or rng.random() < 0.7
    if named and rng.random() < (0.8 if kind == "cup" else 0.55):
        labels["color"] = "other" if rng.random() < 0.12 else _draw(rng, colors)
    for feature in ("size", "shape"):
        if rng.random() < p_feature:
            labels[feature] = _draw(rng, SLOT_VALUES[feature][:-1])
    if subtask == "pour":
        labels["quantity"] = "none" if rng.random() < P_NO_AMOUNT else _draw(rng, ("some", "all"))
    else:
        labels["quantity"] = "none"
    feats = {
        f: _draw(rng, _value_words(f, labels[f], split if labels[f] != "none" else "train"))
        for f in ("color", "size", "shape")
        if labels[f] != "none"
    }
    noun = _draw(rng, _noun_words(kind, split if kind in ("cup", "bowl", "other") else "train"))
    pronoun = kind == "none" and not feats and rng.random() < 0.5
    pattern: PhrasePattern = "adjective" if not feats or rng.random() < 0.7 else "relative"
    phrase = "it" if pronoun else noun_phrase(pattern, noun, **feats)
    labels["position"], labels["negated"] = "none", "none"
    negatable = tuple(f for f in feats if labels[f] != "other")
    if kind in ("cup", "bowl") and negatable and rng.random() < P_NEGATION:
        labels["negated"] = _draw(rng, negatable)
        for f in ("color", "size", "shape"):
            if f != labels["negated"]:
                labels[f] = "none"
        pattern_text = _draw(rng, _negation_patterns(split))
        phrase = pattern_text.format(noun=noun, word=feats[labels["negated"]])
    elif not pronoun and rng.random() < P_POSITION:
        labels["position"] = _draw(rng, SLOT_VALUES["position"][:-1])
        phrase = _with_position(phrase, _draw(rng, _position_words(labels["position"], split)))
    elif not pronoun and rng.random() < P_LANDMARK:
        phrase = f"{phrase} {_landmark(rng, subtask, split)}"
    if subtask == "pick":
        template = _draw_template(rng, (*PICK_TEMPLATES, *EXTRA_PICK))
        fills = {"verb": _draw(rng, _words(PICK_VERBS, PARSER_WORDS["pick verb"], split))}
        fills["cup_phrase"] = phrase
    else:
        q = labels["quantity"]
        extra = (*EXTRA_POUR, *(EXTRA_POUR_ALL if q == "all" else EXTRA_POUR_SOME))
        # a no-amount pour still draws a quantity filler its template does not use, so that
        # every later draw of the corpus is the same whatever the template
        some_or_all = q if q != "none" else "all"
        templates = NO_AMOUNT_POUR if q == "none" else (*pour_templates(q), *extra)
        template = _draw_template(rng, templates)
        fills = {
            "verb": _draw(rng, _words(POUR_VERBS, PARSER_WORDS["pour verb"], split)),
            "quantity": _draw(
                rng, _words(QUANTITY_WORDS[some_or_all], PARSER_WORDS[some_or_all], split)
            ),
            "cup_noun": _held_cup(rng, split),
            "bowl_phrase": phrase,
        }
    text = template.render(fills)
    return Reference(_surface(rng, text), subtask, MappingProxyType(labels))


P_POSITION: Final[float] = 0.2
"""The share of references that say where their object stands."""


def _phrasings(cls: SynonymClass, validation: tuple[str, ...], split: Split) -> tuple[str, ...]:
    """A phrase class in the split's words: its validation phrasings, or its training or
    held-out ones."""
    return validation if split == "validation" else _words(cls, (), split)


def _negation_patterns(split: Split) -> tuple[str, ...]:
    return _phrasings(NEGATION, NEGATION_VALIDATION, split)


def _held_cup(rng: np.random.Generator, split: Split) -> str:
    """The cup a pour sentence names ("mug", "red mug"): its colour is never the slot's."""
    noun = _draw(rng, _words(CUP_NOUNS, (), split))
    if rng.random() >= HELD_CUP_COLOR:
        return noun
    return f"{_color_word(rng, CUP_COLORS)} {noun}"


def _color_word(rng: np.random.Generator, colors: tuple[str, ...]) -> str:
    """A colour drawn from `colors`, said in training words: the colour of an object that
    is not the sentence's (the cup being poured, a neighbour), so no slot's split applies."""
    color = _draw(rng, colors)
    return _draw(rng, _words(COLOR_WORDS[color], PARSER_WORDS[color], "train"))


def _landmark(rng: np.random.Generator, subtask: str, split: Split) -> str:
    """ "next to the red bowl": another object, of the other kind two times in three, named
    by a colour or a size (bowls) in training words; the relation in the split's words."""
    relations = _phrasings(LANDMARK_RELATIONS, LANDMARK_VALIDATION, split)
    own = "cup" if subtask == "pick" else "bowl"
    kind = own if rng.random() < 1 / 3 else ("bowl" if own == "cup" else "cup")
    noun = _draw(rng, (CUP_NOUNS if kind == "cup" else BOWL_NOUNS).words)
    if kind == "bowl" and rng.random() < 0.3:
        word = _draw(rng, SIZE_WORDS[_draw(rng, tuple(SIZE_WORDS))].words)
    else:
        word = _color_word(rng, CUP_COLORS if kind == "cup" else BOWL_COLORS)
    return f"{_draw(rng, relations)} the {word} {noun}"


def _position_words(value: str, split: Split) -> tuple[str, ...]:
    return _phrasings(POSITION_WORDS[value], POSITION_VALIDATION[value], split)


def _with_position(phrase: str, words: str) -> str:
    """ "the red cup" + "left" -> "the left red cup"; + "on the left" -> "the red cup on the
    left" (after a relative clause too: "the bowl that is red on the left")."""
    if " " in words:
        return f"{phrase} {words}"
    return phrase.replace("the ", f"the {words} ", 1)


def _draw_template(rng: np.random.Generator, templates: tuple[Template, ...]) -> Template:
    return templates[int(rng.integers(len(templates)))]


def _surface(rng: np.random.Generator, text: str) -> str:
    """How people type: a capital first letter, a full stop or an exclamation mark."""
    r = rng.random()
    if r < 0.3:
        text = text[0].upper() + text[1:]
    end = rng.random()
    if end < 0.25:
        text += "."
    elif end < 0.32:
        text += "!"
    return text

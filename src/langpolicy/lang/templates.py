"""Sentence structures for the pick and pour sub-tasks, and the noun-phrase patterns."""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from itertools import product
from string import Formatter
from typing import Final, Literal

from langpolicy.constants import QUANTITIES
from langpolicy.errors import InvalidInputError, unknown

MAX_WORDS: Final[int] = 15
"""No generated sentence is longer than this many words."""

SLOTS: Final[tuple[str, ...]] = ("verb", "cup_phrase", "bowl_phrase", "quantity", "cup_noun")
"""Slot names a template may use: {verb} {cup_phrase} {bowl_phrase} {quantity} {cup_noun}."""

PhrasePattern = Literal["adjective", "relative", "shape_relative"]
PHRASE_PATTERNS: Final[tuple[PhrasePattern, ...]] = ("adjective", "relative", "shape_relative")
"""How a noun phrase carries its features: "the small red square bowl" (adjective),
"the bowl that is small red and square" (relative), "the small red bowl that is square"
(shape_relative)."""


@dataclass(frozen=True)
class Template:
    """One sentence structure; `quantities` are the pour quantities it reads naturally with."""

    text: str
    quantities: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        bad = set(self.slots) - set(SLOTS)
        if bad:
            raise ValueError(f"template {self.text!r} has unknown slots {sorted(bad)}")
        bad_q = set(self.quantities) - set(QUANTITIES)
        if bad_q:
            raise ValueError(f"template {self.text!r} has unknown quantities {sorted(bad_q)}")

    @property
    def slots(self) -> tuple[str, ...]:
        """Slot names in order of appearance."""
        return tuple(name for _, name, _, _ in Formatter().parse(self.text) if name is not None)

    @property
    def fixed_words(self) -> int:
        """Number of words outside the slots."""
        return sum(len(literal.split()) for literal, _, _, _ in Formatter().parse(self.text))

    def render(self, fills: Mapping[str, str]) -> str:
        """The sentence with every slot replaced by its filler."""
        missing = [s for s in self.slots if s not in fills]
        if missing:
            raise InvalidInputError(f"template {self.text!r} needs fillers for {missing}")
        return self.text.format_map(fills)


def _pick(*texts: str) -> tuple[Template, ...]:
    return tuple(Template(t) for t in texts)


def _pour(quantities: tuple[str, ...], *texts: str) -> tuple[Template, ...]:
    return tuple(Template(t, quantities) for t in texts)


PICK_TEMPLATES: Final[tuple[Template, ...]] = _pick(
    "{verb} {cup_phrase}",
    "please {verb} {cup_phrase}",
    "{verb} {cup_phrase} please",
    "now {verb} {cup_phrase}",
    "first {verb} {cup_phrase}",
    "can you {verb} {cup_phrase}",
    "could you {verb} {cup_phrase}",
    "would you {verb} {cup_phrase}",
    "i want you to {verb} {cup_phrase}",
    "i need you to {verb} {cup_phrase}",
    "i would like you to {verb} {cup_phrase}",
    "your task is to {verb} {cup_phrase}",
    "go ahead and {verb} {cup_phrase}",
    "you should {verb} {cup_phrase}",
    "try to {verb} {cup_phrase}",
    "the robot should {verb} {cup_phrase}",
    "make sure to {verb} {cup_phrase}",
    "the next step is to {verb} {cup_phrase}",
    "it is time to {verb} {cup_phrase}",
    "carefully {verb} {cup_phrase}",
    "{verb} {cup_phrase} carefully",
    "{verb} {cup_phrase} from the table",
    "{verb} {cup_phrase} off the table",
    "{verb} {cup_phrase} on the table",
    "{verb} {cup_phrase} with the gripper",
    "use the gripper to {verb} {cup_phrase}",
    "use your hand to {verb} {cup_phrase}",
    "{verb} {cup_phrase} and hold it",
    "reach for {cup_phrase} and {verb} it",
    "move to {cup_phrase} and {verb} it",
    "go to {cup_phrase} and {verb} it",
    "find {cup_phrase} and {verb} it",
    "locate {cup_phrase} and {verb} it",
    "pick up {cup_phrase}",
    "pick {cup_phrase} up",
    "please pick up {cup_phrase}",
    "lift {cup_phrase} up",
    "take hold of {cup_phrase}",
    "{cup_phrase} should be picked up",
    "{cup_phrase} needs to be lifted",
)
"""Sentence structures of the pick sub-task."""

_BOTH: Final[tuple[str, ...]] = ("some", "all")

POUR_TEMPLATES: Final[tuple[Template, ...]] = (
    *_pour(
        _BOTH,
        "{verb} {quantity} into {bowl_phrase}",
        "please {verb} {quantity} into {bowl_phrase}",
        "{verb} {quantity} into {bowl_phrase} please",
        "now {verb} {quantity} into {bowl_phrase}",
        "next {verb} {quantity} into {bowl_phrase}",
        "then {verb} {quantity} into {bowl_phrase}",
        "can you {verb} {quantity} into {bowl_phrase}",
        "could you {verb} {quantity} into {bowl_phrase}",
        "would you {verb} {quantity} into {bowl_phrase}",
        "i want you to {verb} {quantity} into {bowl_phrase}",
        "i need you to {verb} {quantity} into {bowl_phrase}",
        "i would like you to {verb} {quantity} into {bowl_phrase}",
        "your task is to {verb} {quantity} into {bowl_phrase}",
        "go ahead and {verb} {quantity} into {bowl_phrase}",
        "you should {verb} {quantity} into {bowl_phrase}",
        "try to {verb} {quantity} into {bowl_phrase}",
        "the robot should {verb} {quantity} into {bowl_phrase}",
        "make sure to {verb} {quantity} into {bowl_phrase}",
        "the next step is to {verb} {quantity} into {bowl_phrase}",
        "it is time to {verb} {quantity} into {bowl_phrase}",
        "carefully {verb} {quantity} into {bowl_phrase}",
        "{verb} {quantity} into {bowl_phrase} carefully",
        "{verb} {quantity} into {bowl_phrase} on the table",
        "{verb} {quantity} in {bowl_phrase}",
        "{verb} {quantity} inside {bowl_phrase}",
        "pour out {quantity} into {bowl_phrase}",
        "let {quantity} fall into {bowl_phrase}",
        "{verb} {quantity} from the {cup_noun} into {bowl_phrase}",
        "tilt the {cup_noun} and {verb} {quantity} into {bowl_phrase}",
        "hold the {cup_noun} above {bowl_phrase} and {verb} {quantity}",
        "into {bowl_phrase} {verb} {quantity}",
        "move to {bowl_phrase} and {verb} {quantity} into it",
        "go to {bowl_phrase} and {verb} {quantity} in it",
        "move over {bowl_phrase} and {verb} {quantity}",
        "aim for {bowl_phrase} and {verb} {quantity}",
        "{bowl_phrase} should receive {quantity}",
        "{bowl_phrase} needs {quantity}",
        "give {bowl_phrase} {quantity}",
    ),
    *_pour(
        ("some",),
        "add {quantity} to {bowl_phrase}",
        "sprinkle {quantity} into {bowl_phrase}",
        "{verb} just {quantity} into {bowl_phrase}",
        "{verb} only {quantity} into {bowl_phrase}",
        "{verb} {quantity} into {bowl_phrase} and keep the rest",
    ),
    *_pour(
        ("all",),
        "empty {quantity} into {bowl_phrase}",
        "fill {bowl_phrase} with {quantity}",
        "{verb} {quantity} into {bowl_phrase} leaving nothing behind",
        "{verb} {quantity} into {bowl_phrase} until the {cup_noun} is empty",
        "{verb} it all into {bowl_phrase}",
        "empty it all into {bowl_phrase}",
    ),
)
"""Sentence structures of the pour sub-task; each names the quantities it suits."""


def pour_templates(quantity: str) -> tuple[Template, ...]:
    """The pour structures that read naturally with `quantity` ('some' or 'all')."""
    if quantity not in QUANTITIES:
        raise unknown("quantity", quantity, QUANTITIES)
    return tuple(t for t in POUR_TEMPLATES if quantity in t.quantities)


def phrase_patterns(has_size: bool, has_color: bool, has_shape: bool) -> tuple[PhrasePattern, ...]:
    """The noun-phrase patterns that can express the given features."""
    n = has_size + has_color + has_shape
    patterns: list[PhrasePattern] = ["adjective"]
    if n >= 1:
        patterns.append("relative")
    if has_shape and n >= 2:
        patterns.append("shape_relative")
    return tuple(patterns)


def _and_join(words: list[str]) -> str:
    if len(words) == 1:
        return words[0]
    return " ".join(words[:-1]) + " and " + words[-1]


def noun_phrase(
    pattern: PhrasePattern,
    noun: str,
    *,
    size: str | None = None,
    color: str | None = None,
    shape: str | None = None,
) -> str:
    """A definite noun phrase, adjectives in the order size, color, shape."""
    adjectives = [w for w in (size, color, shape) if w is not None]
    if pattern not in phrase_patterns(size is not None, color is not None, shape is not None):
        raise unknown(f"phrase pattern for {len(adjectives)} feature(s)", pattern, PHRASE_PATTERNS)
    if pattern == "adjective":
        return " ".join(["the", *adjectives, noun])
    if pattern == "relative":
        return f"the {noun} that is {_and_join(adjectives)}"
    front = [w for w in (size, color) if w is not None]
    return " ".join(["the", *front, noun, "that", "is", str(shape)])


def render_all(
    template: Template, fills: Mapping[str, Iterable[str]], max_words: int = MAX_WORDS
) -> Iterator[str]:
    """Every sentence of at most `max_words` words the template yields from the fillers."""
    slots = template.slots
    missing = [s for s in slots if s not in fills]
    if missing:
        raise InvalidInputError(f"template {template.text!r} needs fillers for {missing}")
    options = [sorted(set(fills[s])) for s in slots]
    for combo in product(*options):
        text = template.render(dict(zip(slots, combo, strict=True)))
        if len(text.split()) <= max_words:
            yield text


def length_histogram(fillers: Iterable[str]) -> dict[int, int]:
    """Number of distinct fillers by word count."""
    hist: dict[int, int] = {}
    for filler in set(fillers):
        n = len(filler.split())
        hist[n] = hist.get(n, 0) + 1
    return hist


def count_fills(
    template: Template,
    fills: Mapping[str, Iterable[str]],
    max_words: int = MAX_WORDS,
    histograms: Mapping[str, Mapping[int, int]] | None = None,
) -> int:
    """Number of sentences of at most `max_words` words the template yields from the fillers.

    Every slot takes any of its distinct fillers; the count is exact when rendering is
    injective (distinct fillers give distinct sentences), which the tests check.
    `histograms` (slot -> `length_histogram` of its fillers) may be passed to save time.
    """
    totals: dict[int, int] = {template.fixed_words: 1}
    for slot in template.slots:
        if histograms is not None and slot in histograms:
            by_length = histograms[slot]
        elif slot in fills:
            by_length = length_histogram(fills[slot])
        else:
            raise InvalidInputError(f"template {template.text!r} needs fillers for {slot!r}")
        combined: dict[int, int] = {}
        for have, ways in totals.items():
            for n, count in by_length.items():
                if have + n <= max_words:
                    combined[have + n] = combined.get(have + n, 0) + ways * count
        totals = combined
    return sum(totals.values())

"""Grounding: which of the seen objects a sentence fits, and what to say when not one.

The parser (`grounding.parser`) reads the sentence into slot distributions; the fit of an
object is the probability that every slot the sentence fills agrees with it:

    fit(o) = P(kind in {kind(o), none}) * prod_f P(f in {f(o), none})   f = color, size, shape

(a feature the sentence excludes, "the cup that is not green", agrees with every object
that lacks the value named: `fit`; a noun the parser never saw, "the vessel", says only
that the object is on the table, cup or bowl, and the sub-task decides which kind; a
feature the object lacks, such as a cup's size, agrees with any tabletop value; a colour
word the parser never saw agrees with each tabletop colour it looks like,
`SlotBelief.color_values`). Only
objects the sub-task can act on compete: cups for a pick, bowls for a pour. An object fits
when fit(o) >= FIT_THRESHOLD. When none does, a clear winner is still taken: the best
object, if its fit reaches `WINNER_FLOOR` and every other's is at most `WINNER_RATIO` of it,
since then the sentence can only be about that one, and the doubt lies in words the parser
reads poorly ("the basin that is circular
should receive a dash": the colour slot spread over five values, the one round bowl at
0.39, the square ones at 0). None fits: "no_match"; several: "ambiguous"; one: "ok".
Where an object stands ("the cup on the left") is relative to the others the sentence fits
(`with_position`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Final

import numpy as np

from langpolicy.errors import InvalidInputError, unknown
from langpolicy.grounding.ordinal import ORDINAL_NAMES
from langpolicy.grounding.parser import SlotBelief
from langpolicy.lang.describe import FEATURES, minimal_features
from langpolicy.lang.slots import SUBTASKS
from langpolicy.lang.templates import noun_phrase
from langpolicy.sim.objects import OBJECT_CLASSES, ObjectClass

FIT_THRESHOLD: Final[float] = 0.5
"""An object fits the sentence when its fit probability reaches this."""
WINNER_FLOOR: Final[float] = 0.2
WINNER_RATIO: Final[float] = 1 / 3
"""A clear winner, when no object reaches FIT_THRESHOLD: fit >= WINNER_FLOOR and every other
object's fit <= WINNER_RATIO times its own. Chosen among four settings (none; 0.25 and 1/2;
0.2 and 1/3; 0.1 and 1/4) on 200 validation scenes (seeds from 900,000) with held-out words
(docs/grounding.md)."""
SOME_FLOOR: Final[float] = 0.03
"""The least P(quantity = some) read as "some". A quantity phrase the parser never saw ("a
smidgen") puts much of its mass on "none", as if no amount were said, but keeps "some"
far above "all"; a pour that truly says no amount leaves "some" near 0. On 600 validation
references (validation words, grounder version 3): P(some) of the "some" sentences 0.121
at the 5th percentile, of the no-amount ones 0.006 at the 95th."""
KIND_OF: Final[dict[str, str]] = {"pick": "cup", "pour": "bowl"}
"""The kind of object each sub-task acts on."""
STATUSES: Final[tuple[str, ...]] = ("ok", "no_match", "ambiguous")
POSITION_PHRASE: Final[dict[str, str]] = {
    "left": "on the left",
    "right": "on the right",
    "middle": "in the middle",
}
"""How messages say the position a sentence asked for: "I see no cup in the middle"."""
INSTRUCTION_QUANTITY: Final[dict[str, str]] = {"some": "some", "all": "everything"}
"""The training words the instruction uses for each quantity."""


@dataclass(frozen=True)
class Seen:
    """One object as perception reports it: its id (a scene id, or ``unmatched:<class>``
    for a detection that matches no object) and the class perception gives it."""

    id: str
    cls: ObjectClass
    x: float = 0.0
    """The horizontal centre of its box in the image (0 left, 1 right): people are told
    about objects from left to right."""


@dataclass(frozen=True)
class Grounding:
    """The answer for one sentence and one sub-task."""

    text: str
    subtask: str
    status: str
    target: str | None
    matches: tuple[str, ...]
    fits: dict[str, float]
    quantity: str | None
    message: str
    instruction: str | None
    """The sentence the policy reads: the target's minimal description in the generator's
    training words, with the quantity ("pour some into the small red bowl"); None unless
    `status` is "ok"."""
    choices: tuple[tuple[str, str], ...] = ()
    """(id, phrase) for a question: the fitting objects if ambiguous, else the objects of
    the sub-task's kind on the table."""
    belief: SlotBelief | None = field(default=None, compare=False)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def to_json(self, attention: dict[str, float] | None = None) -> dict[str, Any]:
        return {
            "status": self.status,
            "target": self.target,
            "matches": list(self.matches),
            "attention": {k: round(v, 4) for k, v in (attention or {}).items()},
            "quantity": self.quantity,
            "message": self.message,
            "subtask": self.subtask,
            "text": self.text,
            "instruction": self.instruction,
            "fits": {k: round(v, 4) for k, v in self.fits.items()},
            "choices": [{"id": i, "phrase": p} for i, p in self.choices],
            "slots": self.belief.to_json()["slots"] if self.belief else None,
            "corrections": [
                {"word": c.word, "reading": c.reading}
                for c in (self.belief.corrections if self.belief else ())
            ],
        }


def seen_from_slots(ids: Sequence[str], features: np.ndarray, mask: np.ndarray) -> list[Seen]:
    """The objects in candidate slots: (6,) ids, (6, 5) features whose column 0 is the class
    value (index / 22), (6,) mask."""
    if features.ndim != 2 or features.shape[0] != len(ids) or mask.shape != (len(ids),):
        raise InvalidInputError(
            f"slots must be ids (K,), features (K, D), mask (K,); got {len(ids)}, "
            f"{features.shape}, {mask.shape}"
        )
    n = len(OBJECT_CLASSES) - 1
    return [
        Seen(str(i), OBJECT_CLASSES[round(float(f[0]) * n)], float(f[1] + f[3]) / 2)
        for i, f, m in zip(ids, features, mask, strict=True)
        if m
    ]


def excluded(negated: Mapping[str, float]) -> Mapping[str, float]:
    """P(negated = f), decided when one feature has P > 0.5: {f: 1, others: 0}; a belief
    split evenly or leaning to "none" is kept as it is."""
    f = max(negated, key=lambda v: negated[v])
    if f == "none" or negated[f] <= 0.5:
        return negated
    return {v: float(v == f) for v in negated}


def fit(belief: SlotBelief, cls: ObjectClass) -> float:
    """The probability that every slot of `belief` agrees with an object of class `cls`.
    A feature the sentence excludes (P(negated = f) = n) agrees when the object does not
    have the value named:

        agree_f(o) = (1 - n) P(f in {f(o), none}) + n (1 - P(f = f(o)))

    When the parser gives one excluded feature more than half its belief, n is that
    feature's alone (`excluded`): "the blue bowl that is not round" split its "not" 0.64 /
    0.22 between shape and colour, and the product then fitted no bowl.
    """
    p = belief.probs
    if belief.kind_word_unknown:  # a noun never seen: only "another object" disagrees
        total = 1.0 - p["kind"]["other"]
    else:
        total = p["kind"][cls.kind] + p["kind"]["none"]
    negated = excluded(p["negated"])
    for f in FEATURES:
        value = cls.features()[f]
        if f == "color" and belief.color_values:  # a colour word read by the survey
            named = float(value in belief.color_values)
            agree = named
        elif value is None:
            named, agree = 0.0, 1.0 - p[f].get("other", 0.0)
        else:
            named, agree = p[f][value], p[f][value] + p[f]["none"]
        n = negated[f]
        total *= (1.0 - n) * agree + n * (1.0 - named)
    return float(total)


def ground(belief: SlotBelief, subtask: str, seen: Sequence[Seen]) -> Grounding:
    """Resolve a parsed sentence against the seen objects for `subtask` ("pick"/"pour"); a
    typing slip that was read as a known word is said first ('Reading "grene" as "green".')."""
    g = _ground(belief, subtask, seen)
    if not belief.corrections:
        return g
    said = ", ".join(f'"{c.word}" as "{c.reading}"' for c in belief.corrections)
    return replace(g, message=f"Reading {said}. {g.message}")


def _ground(belief: SlotBelief, subtask: str, seen: Sequence[Seen]) -> Grounding:
    if subtask not in SUBTASKS:
        raise unknown("sub-task", subtask, SUBTASKS)
    kind = KIND_OF[subtask]
    mine = sorted((s for s in seen if s.cls.kind == kind), key=lambda s: s.x)
    fits = with_position(belief, mine, {s.id: fit(belief, s.cls) for s in mine})
    matches = _matches(fits)
    quantity = _quantity(belief) if subtask == "pour" else None
    if len(matches) == 1:
        target = next(s for s in mine if s.id == matches[0])
        instruction = canonical_instruction(subtask, target, mine, quantity)
        message = _ok_message(subtask, target, mine, quantity)
        return Grounding(
            belief.text, subtask, "ok", target.id, matches, fits, quantity, message,
            instruction, (), belief,
        )  # fmt: skip
    if not matches:
        choices = tuple((s.id, _phrase(s.cls, mine)) for s in mine)
        message = _no_match_message(belief, subtask, mine)
        return Grounding(
            belief.text, subtask, "no_match", None, (), fits, quantity, message, None,
            choices, belief,
        )  # fmt: skip
    fit_seen = [s for s in mine if s.id in matches]
    choices = tuple((s.id, _phrase(s.cls, fit_seen, one=True)) for s in fit_seen)
    message = _which_message(kind, [p for _, p in choices])
    return Grounding(
        belief.text, subtask, "ambiguous", None, matches, fits, quantity, message, None,
        choices, belief,
    )  # fmt: skip


def with_position(
    belief: SlotBelief, mine: Sequence[Seen], fits: dict[str, float]
) -> dict[str, float]:
    """The fits times the agreement of the position slot. Position is relative to the
    objects the rest of the sentence fits (fit >= WINNER_FLOOR), ordered left to right in
    the camera image: "left" agrees with the leftmost of them, "right" with the rightmost,
    "middle" with any between the two (so with none of two); a sentence that counts k from
    a side ("the second bowl from the left", `SlotBelief.rank`) agrees with the k-th from
    it, and with none when fewer than k stand there:

        P(position agrees | o) = p_none + p_left [o k-th from the left]
                                 + p_right [o k-th from the right]
                                 + p_middle [o neither first nor last]   (`mine` sorted by x)
    """
    p = belief.probs["position"]
    if p["none"] >= 1.0:
        return fits
    k = belief.rank
    out = {}
    for s in mine:
        rivals = [r.id for r in mine if r.id == s.id or fits[r.id] >= WINNER_FLOOR]
        i = rivals.index(s.id)
        from_left, from_right = i == k - 1, len(rivals) - i == k
        agree = p["none"] + p["left"] * from_left + p["right"] * from_right
        middle = 0 < i < len(rivals) - 1
        out[s.id] = fits[s.id] * (agree + p["middle"] * middle)
    return out


def _matches(fits: dict[str, float]) -> tuple[str, ...]:
    """The ids that fit, best first: those at FIT_THRESHOLD or above, else a clear winner."""
    ranked = sorted(fits, key=lambda i: -fits[i])
    matches = tuple(i for i in ranked if fits[i] >= FIT_THRESHOLD)
    if matches or not ranked:
        return matches
    best, rest = fits[ranked[0]], [fits[i] for i in ranked[1:]]
    if best >= WINNER_FLOOR and all(v <= WINNER_RATIO * best for v in rest):
        return (ranked[0],)
    return ()


def _quantity(belief: SlotBelief) -> str:
    """ "some" when the sentence says so more than it says all, with P(some) at least
    SOME_FLOOR; else "all": a pour that names no amount ("pour it into the red bowl")
    pours the whole cup."""
    p = belief.probs["quantity"]
    return "some" if p["some"] > p["all"] and p["some"] >= SOME_FLOOR else "all"


# --- words for people -------------------------------------------------------------------------


def _features_named(cls: ObjectClass, among: Sequence[Seen]) -> tuple[str, ...]:
    """The features that tell `cls` apart from the other seen objects; all of them when two
    seen objects have the same class (a double detection)."""
    classes = [s.cls for s in among]
    if classes.count(cls) != 1:
        return tuple(f for f in FEATURES if cls.features()[f] is not None)
    return minimal_features(classes, cls.id, np.random.default_rng(0))


def _phrase(cls: ObjectClass, among: Sequence[Seen], one: bool = False) -> str:
    """ "the small red bowl" (or "the small red one"), naming what tells it apart."""
    feats = {f: str(cls.features()[f]) for f in _features_named(cls, among)}
    return noun_phrase("adjective", "one" if one else cls.kind, **feats)


def _full(cls: ObjectClass) -> str:
    """ "a small round green bowl": every feature, for listing what is on the table."""
    words = [w for w in (cls.size, cls.color, cls.shape) if w is not None]
    return " ".join(["a", *words, cls.kind])


def _listing(mine: Sequence[Seen], kind: str) -> str:
    if not mine:
        return f"I see no {kind} at all."
    names = [_full(s.cls) for s in mine]
    joined = names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]
    return f"On the table: {joined}."


def _asked(belief: SlotBelief, kind: str) -> str:
    """What the sentence asked for, in words: "purple cup", "small square bowl"."""
    words: list[str] = []
    excluded, negated = "none", belief.value("negated")
    for slot in ("size", "color", "shape"):
        value = belief.value(slot)
        if value == "other" or (slot == "color" and belief.color_word):  # the person's word
            value = belief.words[slot]
        if slot == negated:
            excluded = value
        elif value != "none":
            words.append(value)
    noun = belief.value("kind")
    if noun == "other":
        noun = belief.words["kind"]
    elif noun == "none":
        noun = kind
    side = belief.value("position")
    where = POSITION_PHRASE.get(side)
    if where and belief.rank > 1 and side in ("left", "right"):  # "third cup from the left"
        words, where = [ORDINAL_NAMES[belief.rank], *words], f"from the {side}"
    phrase = " ".join([*words, noun, *([where] if where else [])])
    return phrase if excluded == "none" else f"{phrase} that is not {excluded}"


def _no_match_message(belief: SlotBelief, subtask: str, mine: Sequence[Seen]) -> str:
    kind = KIND_OF[subtask]
    said = belief.value("kind")
    if belief.kind_word_unknown and said in KIND_OF.values():
        said = kind  # its cup-or-bowl reading was not held against it (`fit`)
    if said not in (kind, "none"):
        verb = "pick up" if subtask == "pick" else "pour into"
        return f"I can only {verb} a {kind}, not a {_asked(belief, said)}. {_listing(mine, kind)}"
    return f"I see no {_asked(belief, kind)}. {_listing(mine, kind)}"


def _which_message(kind: str, phrases: Sequence[str]) -> str:
    if len(phrases) == 2:
        options = f"{phrases[0]} or {phrases[1]}"
    else:
        options = ", ".join(phrases[:-1]) + " or " + phrases[-1]
    return f"Which {kind} do you mean, {options}?"


def _ok_message(subtask: str, target: Seen, mine: Sequence[Seen], quantity: str | None) -> str:
    phrase = _phrase(target.cls, mine)
    if subtask == "pick":
        return f"Picking up {phrase}."
    amount = "some" if quantity == "some" else "everything"
    return f"Pouring {amount} into {phrase}."


def canonical_instruction(
    subtask: str, target: Seen, mine: Sequence[Seen], quantity: str | None
) -> str:
    """The target's minimal description among the seen objects of its kind, in the
    generator's training words: "grab the red cup", "pour some into the small bowl"."""
    phrase = _phrase(target.cls, mine)
    if subtask == "pick":
        return f"grab {phrase}"
    return f"pour {INSTRUCTION_QUANTITY['some' if quantity == 'some' else 'all']} into {phrase}"


def choice_instruction(grounding: Grounding, choice: str, seen: Sequence[Seen]) -> str:
    """The instruction for the object a person chose (its id) in answer to a question."""
    mine = [s for s in seen if s.cls.kind == KIND_OF[grounding.subtask]]
    for s in mine:
        if s.id == choice:
            return canonical_instruction(grounding.subtask, s, mine, grounding.quantity)
    raise InvalidInputError(
        f"{choice!r} is not one of the choices; valid: "
        + ", ".join(repr(i) for i, _ in grounding.choices)
    )

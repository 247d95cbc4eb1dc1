"""Task descriptions: minimal distinguishing features, pick/pour sentences, reachable count."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from itertools import combinations, product
from typing import Final, Literal, TypeVar

import numpy as np

from langpolicy.constants import QUANTITIES
from langpolicy.errors import InvalidInputError, unknown
from langpolicy.lang.templates import (
    MAX_WORDS,
    PICK_TEMPLATES,
    PhrasePattern,
    Template,
    count_fills,
    length_histogram,
    noun_phrase,
    phrase_patterns,
    pour_templates,
)
from langpolicy.lang.vocabulary import (
    BOWL_NOUNS,
    CUP_NOUNS,
    PICK_VERBS,
    POUR_VERBS,
    SynonymClass,
    feature_words,
    quantity_words,
)
from langpolicy.sim.objects import BOWL_CLASSES, CUP_CLASSES, Kind, ObjectClass, object_class

FEATURES: Final[tuple[str, ...]] = ("color", "size", "shape")
"""The visual features a description may name, in canonical order."""
FEATURE_LETTERS: Final[dict[str, str]] = {"color": "C", "size": "S", "shape": "F"}
FEATURE_SET_NAMES: Final[tuple[str, ...]] = ("none", "C", "S", "F", "C+S", "C+F", "S+F", "C+S+F")

Task = Literal["pick", "pour", "both"]
_T = TypeVar("_T")


@dataclass(frozen=True)
class Description:
    """A generated instruction: its text, the object it refers to, and how it refers to it."""

    text: str
    target: str
    features: str
    quantity: str | None = None


def feature_set_name(features: Iterable[str]) -> str:
    """Name of a feature set: () -> "none", ("color", "size") -> "C+S", ... (order-free)."""
    given = list(features)
    bad = [f for f in given if f not in FEATURES]
    if bad:
        raise unknown("feature", bad[0], FEATURES)
    if len(set(given)) != len(given):
        raise InvalidInputError(f"feature set {given!r} repeats a feature")
    letters = [FEATURE_LETTERS[f] for f in FEATURES if f in given]
    return "+".join(letters) if letters else "none"


def _choice(rng: np.random.Generator, options: Sequence[_T]) -> _T:
    return options[int(rng.integers(len(options)))] if len(options) > 1 else options[0]


def _check_objects(objects: Sequence[ObjectClass]) -> None:
    for obj in objects:
        if not isinstance(obj, ObjectClass):
            raise InvalidInputError(f"scene objects must be ObjectClass instances, got {obj!r}")


def _target_in_scene(objects: Sequence[ObjectClass], target_id: str) -> ObjectClass:
    _check_objects(objects)
    target = object_class(target_id)
    present = [o.id for o in objects]
    count = present.count(target_id)
    if count == 0:
        raise InvalidInputError(
            f"target {target_id!r} is not among the scene objects; present: "
            + (", ".join(repr(i) for i in present) or "none")
        )
    if count > 1:
        raise InvalidInputError(
            f"target {target_id!r} appears {count} times in the scene; it cannot be told apart"
        )
    return target


def _resolve(objects: Sequence[ObjectClass], target_id: str, kind: Kind) -> ObjectClass:
    valid = [c.id for c in (CUP_CLASSES if kind == "cup" else BOWL_CLASSES)]
    if not isinstance(target_id, str) or target_id not in valid:
        try:
            other = object_class(target_id)
        except InvalidInputError:
            raise unknown(f"{kind} id", target_id, valid) from None
        raise InvalidInputError(
            f"target {target_id!r} is a {other.kind}, but the target must be a {kind}; "
            f"valid: {', '.join(repr(v) for v in valid)}"
        )
    return _target_in_scene(objects, target_id)


def minimal_features(
    objects: Sequence[ObjectClass], target_id: str, rng: np.random.Generator
) -> tuple[str, ...]:
    """Smallest set of features telling the target apart from the other objects of its kind.

    Only objects of the target's kind compete (the noun already rules out the others), and
    only features the target has are used (cups: color). Ties among equally small sets are
    broken at random with `rng`. Returns a subset of ``("color", "size", "shape")`` in that
    order; ``()`` when the target is the only object of its kind.
    """
    target = _target_in_scene(objects, target_id)
    mine = target.features()
    rivals = [o.features() for o in objects if o.kind == target.kind and o.id != target.id]
    usable = [f for f in FEATURES if mine[f] is not None]
    for n in range(len(usable) + 1):
        options = [
            combo
            for combo in combinations(usable, n)
            if all(any(r[f] != mine[f] for f in combo) for r in rivals)
        ]
        if options:
            return _choice(rng, options)
    raise InvalidInputError(f"target {target_id!r} cannot be told apart from the other objects")


def _heldout_keys(keys: Sequence[str], rng: np.random.Generator, heldout: bool) -> set[str]:
    """Which of the sentence's synonym classes use their held-out word (at least one if any)."""
    if not heldout or not keys:
        return set()
    picked = {k for k, draw in zip(keys, rng.random(len(keys)), strict=True) if draw < 0.5}
    return picked or {_choice(rng, keys)}


def _compose(
    template: Template,
    phrase_slot: str,
    classes: dict[str, SynonymClass],
    features: tuple[str, ...],
    rng: np.random.Generator,
    heldout: bool,
) -> str:
    """Fill `template`: draw every word, then a noun-phrase pattern that keeps it short enough.

    `classes` holds the synonym classes of the sentence: the slots it uses (verb, quantity,
    cup_noun), "noun" for the target's noun and one entry per named feature.
    """
    used = [k for k in classes if k in template.slots or k == "noun" or k in features]
    held = _heldout_keys(used, rng, heldout)
    words = {k: classes[k].choose(rng, k in held) for k in used}
    feats = {f: words[f] for f in features}
    patterns = phrase_patterns("size" in feats, "color" in feats, "shape" in feats)
    fits: list[str] = []
    for pattern in patterns:
        fills = {k: w for k, w in words.items() if k in template.slots}
        fills[phrase_slot] = noun_phrase(pattern, words["noun"], **feats)
        text = template.render(fills)
        if len(text.split()) <= MAX_WORDS:
            fits.append(text)
    if not fits:  # pragma: no cover - the tests check every template fits with "adjective"
        raise AssertionError(f"template {template.text!r} cannot fit {MAX_WORDS} words")
    return _choice(rng, fits)


def _feature_classes(target: ObjectClass, features: tuple[str, ...]) -> dict[str, SynonymClass]:
    values = target.features()
    return {f: feature_words(f, str(values[f])) for f in features}


def describe_pick(
    objects: Sequence[ObjectClass],
    cup_id: str,
    rng: np.random.Generator,
    heldout: bool = False,
) -> Description:
    """A pick instruction for cup `cup_id` in the scene `objects` (a pure function of its args).

    ``heldout=False`` never uses a held-out word; ``heldout=True`` uses the held-out word of
    at least one synonym class in the sentence.
    """
    target = _resolve(objects, cup_id, "cup")
    features = minimal_features(objects, cup_id, rng)
    text = _sentence("cup", target, features, None, rng, heldout)
    return Description(text, target.id, feature_set_name(features), None)


def describe_pour(
    objects: Sequence[ObjectClass],
    bowl_id: str,
    quantity: Literal["some", "all"],
    rng: np.random.Generator,
    heldout: bool = False,
) -> Description:
    """A pour instruction: `quantity` ('some' or 'all') of the held cup into bowl `bowl_id`.

    Held-out words behave as in `describe_pick`.
    """
    if quantity not in QUANTITIES:
        raise unknown("quantity", quantity, QUANTITIES)
    target = _resolve(objects, bowl_id, "bowl")
    features = minimal_features(objects, bowl_id, rng)
    text = _sentence("bowl", target, features, quantity, rng, heldout)
    return Description(text, target.id, feature_set_name(features), quantity)


# --- descriptions that fit nothing, or several objects -------------------------------------


@dataclass(frozen=True)
class Unresolvable:
    """A generated instruction that names no object of the scene (``status`` "no_match") or
    several (``"ambiguous"``; `matches` are their ids, in scene order)."""

    text: str
    status: Literal["no_match", "ambiguous"]
    kind: Kind
    matches: tuple[str, ...]
    features: str
    quantity: str | None = None


def _sentence(
    kind: Kind,
    pivot: ObjectClass,
    features: tuple[str, ...],
    quantity: str | None,
    rng: np.random.Generator,
    heldout: bool,
) -> str:
    if kind == "cup":
        template = _choice(rng, PICK_TEMPLATES)
        classes = {"verb": PICK_VERBS, "noun": CUP_NOUNS, **_feature_classes(pivot, features)}
        return _compose(template, "cup_phrase", classes, features, rng, heldout)
    q = quantity if quantity in QUANTITIES else "all"
    classes = {
        "verb": POUR_VERBS,
        "quantity": quantity_words(q),
        "cup_noun": CUP_NOUNS,
        "noun": BOWL_NOUNS,
        **_feature_classes(pivot, features),
    }
    return _compose(_choice(rng, pour_templates(q)), "bowl_phrase", classes, features, rng, heldout)


def _fits(obj: ObjectClass, pivot: ObjectClass, features: tuple[str, ...]) -> bool:
    mine, theirs = obj.features(), pivot.features()
    return all(mine[f] == theirs[f] for f in features)


def describe_no_match(
    objects: Sequence[ObjectClass],
    kind: Kind,
    rng: np.random.Generator,
    quantity: str | None = None,
    heldout: bool = False,
) -> Unresolvable | None:
    """An instruction for an object of `kind` that is not in the scene: a class absent from
    `objects`, named by the smallest feature set that no present object of `kind` has
    ("the green cup" beside a red and a blue cup). None when every class of `kind` is
    present. `quantity` ("some"/"all") fills a pour sentence."""
    _check_objects(objects)
    present = {o.id for o in objects}
    pool = [c for c in (CUP_CLASSES if kind == "cup" else BOWL_CLASSES) if c.id not in present]
    if not pool:
        return None
    absent = _choice(rng, pool)
    features = minimal_features([*objects, absent], absent.id, rng)
    text = _sentence(kind, absent, features, quantity, rng, heldout)
    q = quantity if kind == "bowl" else None
    return Unresolvable(text, "no_match", kind, (), feature_set_name(features), q)


def describe_ambiguous(
    objects: Sequence[ObjectClass],
    kind: Kind,
    rng: np.random.Generator,
    quantity: str | None = None,
    heldout: bool = False,
) -> Unresolvable | None:
    """An instruction that fits two or more objects of `kind` in the scene: a feature set
    (possibly empty) whose values two objects share ("the cup" with two cups, "the red
    bowl" with two red bowls), drawn uniformly over all such (object, feature set) pairs.
    None when no two objects of `kind` share any description."""
    _check_objects(objects)
    mine = [o for o in objects if o.kind == kind]
    options: list[tuple[ObjectClass, tuple[str, ...]]] = []
    for pivot in mine:
        usable = [f for f in FEATURES if pivot.features()[f] is not None]
        for n in range(len(usable) + 1):
            for combo in combinations(usable, n):
                if sum(_fits(o, pivot, combo) for o in mine) >= 2:
                    options.append((pivot, combo))
    if not options:
        return None
    pivot, features = _choice(rng, options)
    text = _sentence(kind, pivot, features, quantity, rng, heldout)
    matches = tuple(o.id for o in mine if _fits(o, pivot, features))
    q = quantity if kind == "bowl" else None
    return Unresolvable(text, "ambiguous", kind, matches, feature_set_name(features), q)


# --- reachable descriptions ----------------------------------------------------------------


def _words(cls: SynonymClass, include_heldout: bool) -> tuple[str, ...]:
    return cls.all_words if include_heldout else cls.words


def _phrases(
    targets: Sequence[ObjectClass], nouns: SynonymClass, include_heldout: bool
) -> frozenset[str]:
    """Every noun phrase that can describe one of `targets` with any reachable feature set.

    Every subset of a target's features is the unique minimal set in some scene (the target
    plus, for each feature in the subset, an object differing from it in that feature only).
    """
    phrases: set[str] = set()
    for target in targets:
        values = target.features()
        usable = [f for f in FEATURES if values[f] is not None]
        for n in range(len(usable) + 1):
            for subset in combinations(usable, n):
                lists = [_words(feature_words(f, str(values[f])), include_heldout) for f in subset]
                patterns: tuple[PhrasePattern, ...] = phrase_patterns(
                    "size" in subset, "color" in subset, "shape" in subset
                )
                for pattern, noun, combo in product(
                    patterns, _words(nouns, include_heldout), product(*lists)
                ):
                    feats = dict(zip(subset, combo, strict=True))
                    phrases.add(noun_phrase(pattern, noun, **feats))
    return frozenset(phrases)


@cache
def cup_phrases(include_heldout: bool = False) -> frozenset[str]:
    """Every noun phrase a pick description can use for its cup."""
    return _phrases(CUP_CLASSES, CUP_NOUNS, include_heldout)


@cache
def bowl_phrases(include_heldout: bool = False) -> frozenset[str]:
    """Every noun phrase a pour description can use for its bowl."""
    return _phrases(BOWL_CLASSES, BOWL_NOUNS, include_heldout)


def pick_fills(include_heldout: bool = False) -> dict[str, frozenset[str]]:
    """Slot fillers reachable in pick descriptions."""
    return {
        "verb": frozenset(_words(PICK_VERBS, include_heldout)),
        "cup_phrase": cup_phrases(include_heldout),
    }


def pour_fills(quantity: str, include_heldout: bool = False) -> dict[str, frozenset[str]]:
    """Slot fillers reachable in pour descriptions of `quantity`."""
    return {
        "verb": frozenset(_words(POUR_VERBS, include_heldout)),
        "quantity": frozenset(_words(quantity_words(quantity), include_heldout)),
        "cup_noun": frozenset(_words(CUP_NOUNS, include_heldout)),
        "bowl_phrase": bowl_phrases(include_heldout),
    }


def count_reachable(task: Task = "both", include_heldout: bool = False) -> int:
    """Number of distinct descriptions the generator can produce over all scenes and draws.

    With ``include_heldout=False`` (default) only training sentences (``heldout=False``)
    count; with True, sentences that use held-out words count as well. Exact, given that
    rendering is injective (checked in the tests by enumeration).
    """
    if task not in ("pick", "pour", "both"):
        raise unknown("task", task, ("pick", "pour", "both"))
    total = 0
    if task in ("pick", "both"):
        total += _count(PICK_TEMPLATES, pick_fills(include_heldout))
    if task in ("pour", "both"):
        for quantity in QUANTITIES:
            total += _count(pour_templates(quantity), pour_fills(quantity, include_heldout))
    return total


def _count(templates: Sequence[Template], fills: Mapping[str, frozenset[str]]) -> int:
    hists = {slot: length_histogram(words) for slot, words in fills.items()}
    return sum(count_fills(t, fills, histograms=hists) for t in templates)

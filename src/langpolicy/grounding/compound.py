"""One sentence for the whole task: "pick up the red cup and pour some into the pink bowl".

The paper gives the policy one sentence per sub-task, and so do `run`'s two arguments. A
person who types the whole task at once should not have the second half ignored (and the
seed's own pour done instead), nor the first half read as a pour. `split_task` cuts such a
sentence at a conjunction ("and", "then", "and then", "after that", ";", ". ") into a pick
clause and a pour clause, and asks the parser which cut, if any, makes sense: the left
side must name a cup and the right side a bowl (or, as in "and pour it into the pink one",
leave the kind unsaid).

    score(cut) = P(kind = cup | left) * (P(kind = bowl | right) + P(kind = none | right))

The best cut is kept when its score is at least `MIN_SCORE` and one side says its kind
(P(cup | left) >= 0.5 or P(bowl | right) >= 0.5). At a word of sequence ("then") a left
side that leaves its kind unsaid counts as a cup too: P(cup | left) + P(none | left). A
sentence without such a cut is one sub-task's sentence, as before.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Final

from langpolicy.grounding.parser import Grounder, SlotBelief

MIN_SCORE: Final[float] = 0.5
"""A cut is taken when the parser is at least this sure of it (see the module's formula)."""
SAID: Final[float] = 0.5
"""A side "says its kind" when the parser gives that kind at least this probability."""
SEQUENCE: Final[str] = r"(?:and\s+)?(?:then|afterwards|after\s+that|next(?!\s+to\b))"
CONJUNCTION: Final[re.Pattern[str]] = re.compile(
    rf"(?:\s*,)?\s+(?P<sequence>{SEQUENCE})\s+|(?:\s*,)?\s+and\s+"
    r"|\s*(?P<stop>[;]|(?<=[a-z])\.)\s+",
    re.IGNORECASE,
)
"""Where a whole-task sentence may be cut; neither side keeps the conjunction. A word of
sequence ("then", "after that") or a full stop says that a second sub-task follows, so its
cut is taken even when neither side names its kind ("grab the green one, then pour it
into the pink one"); a bare "and" needs one side that does."""


@dataclass(frozen=True)
class TaskSplit:
    """A whole-task sentence as its two sub-tasks' sentences."""

    pick: str
    pour: str
    score: float
    """The parser's confidence in the cut (the module's formula), in [0, 1]."""


@dataclass(frozen=True)
class Cut:
    """A sentence cut at one conjunction: the candidate pick and pour sentences."""

    left: str
    right: str
    sequenced: bool
    """Cut at a word of sequence or a full stop, not a bare "and"."""


def cuts(text: str) -> list[Cut]:
    """Every cut of `text` at one conjunction with both sides non-empty, in reading order."""
    out = []
    for m in CONJUNCTION.finditer(text):
        left, right = text[: m.start()].strip(" ,"), text[m.end() :].strip(" ,")
        if left and right:
            out.append(Cut(left, right, bool(m.group("sequence") or m.group("stop"))))
    return out


def _score(cut: Cut, left: SlotBelief, right: SlotBelief) -> float | None:
    """The cut's score (the module's formula), None when it cannot be the task's cut."""
    kl, kr = left.probs["kind"], right.probs["kind"]
    if kl["cup"] + kl["none"] < MIN_SCORE:  # the left side names something else
        return None
    said = kl["cup"] >= SAID or kr["bowl"] >= SAID
    if not (said or cut.sequenced):
        return None
    return (kl["cup"] + (kl["none"] if cut.sequenced and not said else 0.0)) * (
        kr["bowl"] + kr["none"]
    )


def split_task(text: str, grounder: Grounder) -> TaskSplit | None:
    """The pick and pour sentences of a sentence that says both, or None when it says one
    (no cut, or none that the parser reads as a cup, then a bowl)."""
    pairs = cuts(text)
    if not pairs:
        return None
    beliefs = grounder.parse_batch([side for c in pairs for side in (c.left, c.right)])
    best: TaskSplit | None = None
    for i, c in enumerate(pairs):
        score = _score(c, beliefs[2 * i], beliefs[2 * i + 1])
        if score is not None and score >= MIN_SCORE and (best is None or score > best.score):
            best = TaskSplit(c.left, c.right, score)
    return best

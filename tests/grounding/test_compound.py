"""grounding.compound: a whole-task sentence is cut into its pick and pour sentences where
the parser reads a cup on the left and a bowl (or no kind) on the right, and only there."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import pytest

from langpolicy.grounding.compound import MIN_SCORE, cuts, split_task
from langpolicy.grounding.parser import SlotBelief, load_grounder
from langpolicy.lang.slots import SLOT_VALUES


def test_sentences_are_cut_at_conjunctions_and_full_stops_not_inside_phrases() -> None:
    got = [(c.left, c.right, c.sequenced) for c in cuts("grab the red cup and then pour it out")]
    assert got == [("grab the red cup", "pour it out", True)]
    assert [(c.left, c.right) for c in cuts("Take the mug. Pour half into the bowl.")] == [
        ("Take the mug", "Pour half into the bowl.")
    ]
    assert [c.right for c in cuts("lift the cup and after that tip it")] == ["tip it"]
    assert [c.sequenced for c in cuts("lift the cup, and tip it")] == [False]
    assert cuts("pick up the cup next to the bowl") == []  # "next to" is no sequence
    assert cuts("pick up the cup then") == []  # nothing on the right
    assert cuts("pick up the red cup") == []


class KindsGrounder:
    """A parser stand-in that reads only the kind slot, from a table."""

    def __init__(self, kinds: Mapping[str, Mapping[str, float]]) -> None:
        self.kinds = kinds

    def parse_batch(self, texts: Sequence[str]) -> list[SlotBelief]:
        out = []
        for t in texts:
            probs = {s: {v: float(v == "none") for v in vals} for s, vals in SLOT_VALUES.items()}
            probs["kind"] = {v: self.kinds[t].get(v, 0.0) for v in SLOT_VALUES["kind"]}
            out.append(SlotBelief(t, probs, {}))
        return out


def _split(text: str, **kinds: dict[str, float]):  # type: ignore[no-untyped-def]
    table = {k.replace("_", " "): v for k, v in kinds.items()}
    return split_task(text, KindsGrounder(table))  # type: ignore[arg-type]


def test_a_cut_is_taken_at_a_score_of_min_score_and_not_below() -> None:
    # score = P(cup | left) * (P(bowl | right) + P(none | right)), the module's formula
    at = _split("a cup and b bowl", a_cup={"cup": 1.0}, b_bowl={"bowl": MIN_SCORE})
    assert at is not None and (at.pick, at.pour) == ("a cup", "b bowl")
    assert at.score == pytest.approx(MIN_SCORE)
    below = _split("a cup and b bowl", a_cup={"cup": 1.0}, b_bowl={"bowl": MIN_SCORE - 0.01})
    assert below is None
    # the left side naming a bowl (or anything but a cup) is no pick
    assert _split("a cup and b bowl", a_cup={"bowl": 1.0}, b_bowl={"bowl": 1.0}) is None


def test_a_bare_and_needs_a_named_kind_and_a_word_of_sequence_does_not() -> None:
    unsaid = {"none": 1.0}
    assert _split("grab it and tip it", grab_it=unsaid, tip_it=unsaid) is None
    split = _split("grab it, then tip it", grab_it=unsaid, tip_it=unsaid)
    assert split is not None and (split.pick, split.pour) == ("grab it", "tip it")


def test_the_best_of_several_cuts_is_kept() -> None:
    text = "get the cup and the bowl then pour it"
    split = _split(
        text,
        get_the_cup={"cup": 1.0},
        the_bowl_then_pour_it={"bowl": 0.6},
        get_the_cup_and_the_bowl={"cup": 0.5, "bowl": 0.5},
        pour_it={"none": 1.0},
    )
    assert split is not None and split.pour == "the bowl then pour it"  # 1.0 * 0.6 > 0.5 * 1.0


def test_the_shipped_parser_cuts_whole_tasks_and_leaves_single_sentences() -> None:
    g = load_grounder()
    split = split_task("pick up the red cup and pour some into the pink bowl", g)
    assert split is not None
    assert (split.pick, split.pour) == ("pick up the red cup", "pour some into the pink bowl")
    split = split_task("grab the green one, then pour it into the pink one", g)
    assert split is not None and split.pour == "pour it into the pink one"
    assert split_task("pick up the red and green cup", g) is None
    assert split_task("pour a bit into the pink bowl and then put the cup down", g) is None

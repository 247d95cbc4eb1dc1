"""Grounding logic on hand-written slot beliefs: fits computed by hand, the three statuses
on both sides of the threshold, the words a person reads, the instruction the policy reads."""

from __future__ import annotations

import numpy as np
import pytest

from langpolicy.errors import InvalidInputError
from langpolicy.grounding.parser import SlotBelief
from langpolicy.grounding.resolve import (
    FIT_THRESHOLD,
    WINNER_FLOOR,
    WINNER_RATIO,
    Seen,
    choice_instruction,
    fit,
    ground,
    seen_from_slots,
    with_position,
)
from langpolicy.lang.slots import SLOT_VALUES
from langpolicy.sim.objects import object_class


def belief(text: str = "", **given: dict[str, float] | str) -> SlotBelief:
    """A belief with every slot "none" unless given: a value name (p = 1) or a dict."""
    probs = {}
    for slot, values in SLOT_VALUES.items():
        g = given.get(slot, "none")
        d = {v: 0.0 for v in values}
        if isinstance(g, str):
            d[g] = 1.0
        else:
            d.update(g)
        probs[slot] = d
    words = {k: "purple" if k == "color" else "spoon" for k in SLOT_VALUES}
    return SlotBelief(text, probs, words)


def seen(*ids: str) -> list[Seen]:
    return [Seen(i, object_class(i)) for i in ids]


TWO_CUPS = seen("cup-red", "cup-blue", "bowl-small-round-red", "bowl-large-square-green")


def test_fit_multiplies_the_agreement_of_every_slot() -> None:
    b = belief(
        kind={"cup": 0.7, "none": 0.2, "bowl": 0.1}, color={"red": 0.6, "none": 0.1, "blue": 0.3}
    )
    # kind: 0.7 + 0.2 = 0.9; color: 0.6 + 0.1 = 0.7; size and shape "none": 1
    assert fit(b, object_class("cup-red")) == pytest.approx(0.63)
    assert fit(b, object_class("cup-blue")) == pytest.approx(0.9 * 0.4)
    # a bowl: kind 0.1 + 0.2
    assert fit(b, object_class("bowl-small-round-red")) == pytest.approx(0.3 * 0.7)


def test_a_feature_the_object_lacks_agrees_unless_the_sentence_names_another_world() -> None:
    b = belief(kind="cup", size="small")  # cups have no size
    assert fit(b, object_class("cup-green")) == pytest.approx(1.0)


def test_one_fitting_cup_is_ok_with_the_instruction_the_policy_reads() -> None:
    g = ground(belief("grab the red mug", kind="cup", color="red"), "pick", TWO_CUPS)
    assert (g.status, g.target, g.matches) == ("ok", "cup-red", ("cup-red",))
    assert g.instruction == "grab the red cup"
    assert g.message == "Picking up the red cup."
    assert g.quantity is None


def test_a_colour_that_no_cup_has_is_no_match_and_lists_the_cups() -> None:
    g = ground(belief(kind="cup", color="green"), "pick", TWO_CUPS)
    assert (g.status, g.target, g.matches, g.instruction) == ("no_match", None, (), None)
    assert g.message == "I see no green cup. On the table: a red cup and a blue cup."
    assert [c for c, _ in g.choices] == ["cup-red", "cup-blue"]


def test_a_colour_of_no_tabletop_object_is_named_by_the_word_used() -> None:
    g = ground(belief(kind="cup", color="other"), "pick", TWO_CUPS)
    assert g.status == "no_match"
    assert g.message.startswith("I see no purple cup.")


def test_a_colour_word_the_parser_never_saw_is_named_by_that_word() -> None:
    # the colour survey reads "salmon" as the table's red or pink (grounding.colors); asking
    # about it says the person's word, not "red"
    b = belief("pour it into the salmon bowl", kind="bowl", color={"red": 0.5, "pink": 0.5})
    salmon = SlotBelief(b.text, b.probs, {**b.words, "color": "salmon"}, "salmon", ("red", "pink"))
    g = ground(salmon, "pour", seen("cup-red", "bowl-small-round-yellow", "bowl-large-round-green"))
    assert g.status == "no_match"
    assert g.message.startswith("I see no salmon bowl. On the table: a small yellow round bowl")


def test_a_colour_word_between_two_colours_fits_either_and_asks_when_both_are_there() -> None:
    b = belief("pour it into the salmon bowl", kind="bowl", color={"red": 0.5, "pink": 0.5})
    salmon = SlotBelief(b.text, b.probs, {**b.words, "color": "salmon"}, "salmon", ("red", "pink"))
    # fit: kind 1 * colour 1 (pink is one of the two) * size, shape "none" 1
    assert fit(salmon, object_class("bowl-small-round-pink")) == pytest.approx(1.0)
    assert fit(salmon, object_class("bowl-small-round-green")) == 0.0
    g = ground(salmon, "pour", seen("cup-red", "bowl-small-round-pink", "bowl-small-round-green"))
    assert (g.status, g.target) == ("ok", "bowl-small-round-pink")
    g = ground(salmon, "pour", seen("cup-red", "bowl-small-round-pink", "bowl-small-round-red"))
    assert (g.status, set(g.matches)) == (
        "ambiguous", {"bowl-small-round-pink", "bowl-small-round-red"}
    )  # fmt: skip
    assert g.message == "Which bowl do you mean, the pink one or the red one?"
    # a word of one colour only ("maroon": red) still picks the red bowl of the two
    maroon = SlotBelief(b.text, b.probs, {**b.words, "color": "maroon"}, "maroon", ("red",))
    g = ground(maroon, "pour", seen("cup-red", "bowl-small-round-pink", "bowl-small-round-red"))
    assert (g.status, g.target) == ("ok", "bowl-small-round-red")


def test_a_clear_winner_below_the_threshold_on_both_sides_of_its_edges() -> None:
    assert (WINNER_FLOOR, WINNER_RATIO) == (0.2, 1 / 3)

    def status(red: float, blue: float) -> tuple[str, str | None]:
        rest = 1.0 - red - blue
        g = ground(belief(kind="cup", color={"red": red, "blue": blue, "green": rest}),
                   "pick", TWO_CUPS)  # fmt: skip
        return g.status, g.target

    assert status(0.30, 0.09) == ("ok", "cup-red")  # 0.09 <= 0.30 / 3
    assert status(0.30, 0.11) == ("no_match", None)  # 0.11 > 0.30 / 3
    assert status(0.20, 0.0) == ("ok", "cup-red")  # at the floor
    assert status(0.19, 0.0) == ("no_match", None)  # below it


def test_two_fitting_cups_are_ambiguous_and_the_question_tells_them_apart() -> None:
    g = ground(belief(kind="cup"), "pick", TWO_CUPS)
    assert g.status == "ambiguous" and set(g.matches) == {"cup-red", "cup-blue"}
    assert g.message in (
        "Which cup do you mean, the red one or the blue one?",
        "Which cup do you mean, the blue one or the red one?",
    )
    assert g.target is None and g.instruction is None


def test_the_threshold_on_both_sides_of_its_edge() -> None:
    assert FIT_THRESHOLD == 0.5
    at = belief(kind="cup", color={"red": 0.5, "blue": 0.5})  # both cups fit at exactly 0.5
    assert ground(at, "pick", TWO_CUPS).status == "ambiguous"
    below = belief(kind="cup", color={"red": 0.51, "blue": 0.49})
    g = ground(below, "pick", TWO_CUPS)
    assert (g.status, g.target) == ("ok", "cup-red")
    neither = belief(kind="cup", color={"red": 0.49, "blue": 0.49, "green": 0.02})
    assert ground(neither, "pick", TWO_CUPS).status == "no_match"


def test_a_pour_reads_the_quantity_and_names_the_bowl_by_what_tells_it_apart() -> None:
    b = belief(kind="bowl", size="small", quantity={"some": 0.8, "all": 0.2})
    g = ground(b, "pour", TWO_CUPS)
    assert (g.status, g.target, g.quantity) == ("ok", "bowl-small-round-red", "some")
    # the two bowls differ in size, colour and shape: one feature tells them apart
    assert g.instruction in (
        "pour some into the small bowl",
        "pour some into the red bowl",
        "pour some into the round bowl",
    )
    everything = ground(belief(kind="bowl", color="green", quantity="all"), "pour", TWO_CUPS)
    assert everything.instruction is not None
    assert everything.instruction.startswith("pour everything into the ")


def test_the_wrong_kind_for_the_subtask_says_what_the_robot_can_do() -> None:
    g = ground(belief(kind="bowl", color="red"), "pick", TWO_CUPS)
    assert g.status == "no_match"
    assert g.message.startswith("I can only pick up a cup, not a red bowl.")
    h = ground(belief(kind="cup", color="red"), "pour", TWO_CUPS)
    assert h.status == "no_match" and h.message.startswith("I can only pour into a bowl")


def test_a_noun_the_parser_never_saw_is_not_held_against_either_kind() -> None:
    """ "pour some into the red vessel", "vessel" read as a cup: known, the cup reading
    refuses the pour; unknown, only "other" disagrees, and the sub-task picks the bowl."""
    b = belief("pour some into the red vessel", kind={"cup": 0.7, "bowl": 0.1, "other": 0.2},
               color="red")  # fmt: skip
    red_bowl = object_class("bowl-small-round-red")
    assert fit(b, red_bowl) == pytest.approx(0.1)  # kind: bowl 0.1 + none 0
    known = ground(b, "pour", TWO_CUPS)
    assert known.status == "no_match" and known.message.startswith("I can only pour into")
    unknown = SlotBelief(b.text, b.probs, {**b.words, "kind": "vessel"}, kind_word_unknown=True)
    assert fit(unknown, red_bowl) == pytest.approx(0.8)  # 1 - P(other)
    g = ground(unknown, "pour", TWO_CUPS)
    assert g.status == "ok" and g.target == "bowl-small-round-red"
    # no bowl of the colour: the message does not claim it was asked to pour into a cup
    yellow = belief("pour into the yellow vessel", kind="cup", color="yellow")
    words = {**yellow.words, "kind": "vessel"}
    h = ground(SlotBelief(yellow.text, yellow.probs, words, kind_word_unknown=True),
               "pour", TWO_CUPS)  # fmt: skip
    assert h.status == "no_match" and h.message.startswith("I see no ")
    # a noun for something else ("other" above the threshold) is still refused as such
    other = belief("pour into the vessel", kind={"other": 0.6, "cup": 0.4})
    g = ground(SlotBelief(other.text, other.probs, words, kind_word_unknown=True),
               "pour", TWO_CUPS)  # fmt: skip
    assert g.status == "no_match"
    assert g.message.startswith("I can only pour into a bowl, not a vessel.")


def test_a_chosen_answer_gives_that_objects_instruction() -> None:
    g = ground(belief(kind="cup"), "pick", TWO_CUPS)
    assert choice_instruction(g, "cup-blue", TWO_CUPS) == "grab the blue cup"
    with pytest.raises(InvalidInputError, match="not one of the choices"):
        choice_instruction(g, "cup-green", TWO_CUPS)


def test_seen_objects_come_from_the_candidate_slots_class_values() -> None:
    features = np.zeros((6, 5), dtype=np.float32)
    features[0, 0] = object_class("cup-blue").index / 22
    features[1, 0] = object_class("bowl-large-round-pink").index / 22
    mask = np.array([True, True, False, False, False, False])
    ids = ("cup-blue", "unmatched:bowl-large-round-pink", "", "", "", "")
    got = seen_from_slots(ids, features, mask)
    assert [(s.id, s.cls.id) for s in got] == [
        ("cup-blue", "cup-blue"),
        ("unmatched:bowl-large-round-pink", "bowl-large-round-pink"),
    ]
    with pytest.raises(InvalidInputError):
        seen_from_slots(ids[:3], features, mask)


def test_the_json_answer_holds_every_field_rounded_to_four_places() -> None:
    b = belief("grab the cup", kind="cup")
    g = ground(b, "pick", TWO_CUPS)
    got = g.to_json({"cup-red": 0.123456, "cup-blue": 0.876544})
    assert got == {
        "status": "ambiguous",
        "target": None,
        "matches": ["cup-red", "cup-blue"],
        "attention": {"cup-red": 0.1235, "cup-blue": 0.8765},
        "quantity": None,
        "message": g.message,
        "subtask": "pick",
        "text": "grab the cup",
        "instruction": None,
        "fits": {"cup-red": 1.0, "cup-blue": 1.0},
        "choices": [{"id": c, "phrase": p} for c, p in g.choices],
        "slots": {"kind": "cup", "color": "none", "size": "none", "shape": "none",
                  "quantity": "none", "position": "none", "negated": "none"},
        "corrections": [],
    }  # fmt: skip
    assert g.to_json()["attention"] == {}
    assert g.belief is b and g.ok is False
    third = belief(kind="cup", color={"red": 0.333333, "none": 0.0, "blue": 0.666667})
    assert ground(third, "pick", TWO_CUPS).to_json()["fits"] == {
        "cup-red": 0.3333,
        "cup-blue": 0.6667,
    }


def test_matches_are_ordered_by_fit_and_an_ok_answer_offers_no_choices() -> None:
    b = belief(kind="cup", color={"red": 0.35, "blue": 0.6, "none": 0.05})
    g = ground(b, "pick", TWO_CUPS)
    assert g.fits == pytest.approx({"cup-red": 0.4, "cup-blue": 0.65})
    assert (g.status, g.target, g.choices) == ("ok", "cup-blue", ())
    both = belief(kind="cup", color={"red": 0.3, "blue": 0.2, "none": 0.5})
    assert ground(both, "pick", TWO_CUPS).matches == ("cup-red", "cup-blue")  # 0.8 > 0.7


def test_a_pours_message_says_the_amount() -> None:
    some = ground(belief(kind="bowl", color="green", quantity="some"), "pour", TWO_CUPS)
    assert some.message.startswith("Pouring some into the ")
    everything = ground(belief(kind="bowl", color="green", quantity="all"), "pour", TWO_CUPS)
    assert everything.message.startswith("Pouring everything into the ")
    assert everything.quantity == "all"


def test_two_detections_of_one_class_are_named_by_every_feature() -> None:
    twice = [*seen("cup-red"), Seen("unmatched:bowl-small-round-red", object_class(
        "bowl-small-round-red")), *seen("bowl-small-round-red")]  # fmt: skip
    g = ground(belief(kind="bowl"), "pour", twice)
    assert g.status == "ambiguous"
    assert [p for _, p in g.choices] == ["the small red round one", "the small red round one"]


def test_an_unknown_subtask_is_refused_with_the_valid_ones() -> None:
    with pytest.raises(InvalidInputError, match=r"unknown sub-task 'push'; valid: 'pick', 'pour'"):
        ground(belief(kind="cup"), "push", TWO_CUPS)


def test_seen_objects_sit_at_their_boxs_horizontal_centre_and_the_last_class_is_reachable() -> None:
    features = np.zeros((6, 5), dtype=np.float32)
    features[0] = [1.0, 0.2, 0.1, 0.6, 0.5]  # class value 1.0: the last of the 23 classes
    mask = np.array([True, False, False, False, False, False])
    (only,) = seen_from_slots(("x", "", "", "", "", ""), features, mask)
    assert only.cls.id == "bowl-small-square-pink"  # sim.objects builds it last
    assert only.x == pytest.approx(0.4)
    with pytest.raises(InvalidInputError):
        seen_from_slots(("x",) * 6, features, mask[:5])
    with pytest.raises(InvalidInputError):
        seen_from_slots(("x",) * 6, features[:, :, None], mask)


def xs(*placed: tuple[str, float]) -> list[Seen]:
    """Objects at image positions x (0 left, 1 right)."""
    return [Seen(i, object_class(i), x) for i, x in placed]


THREE_CUPS = xs(
    ("cup-red", 0.7), ("cup-blue", 0.2), ("cup-green", 0.45), ("bowl-small-round-red", 0.9)
)


@pytest.mark.parametrize(
    ("position", "target"),
    [("left", "cup-blue"), ("right", "cup-red"), ("middle", "cup-green")],
)
def test_a_position_picks_the_object_standing_there(position: str, target: str) -> None:
    g = ground(belief("grab the cup", kind="cup", position=position), "pick", THREE_CUPS)
    assert (g.status, g.target) == ("ok", target)
    # the policy reads the target's features, not where it stands
    assert g.instruction == f"grab the {target.removeprefix('cup-')} cup"


def test_a_position_is_relative_to_the_objects_the_rest_of_the_sentence_fits() -> None:
    # two pink bowls and a green one further left: "the pink bowl on the left" is the left
    # one of the two pink bowls, not the green one
    scene = xs(("cup-red", 0.5), ("bowl-small-round-green", 0.1),
               ("bowl-small-round-pink", 0.4), ("bowl-large-square-pink", 0.8))  # fmt: skip
    g = ground(belief(kind="bowl", color="pink", position="left"), "pour", scene)
    assert (g.status, g.target) == ("ok", "bowl-small-round-pink")
    g = ground(belief(kind="bowl", position="left"), "pour", scene)
    assert (g.status, g.target) == ("ok", "bowl-small-round-green")


def test_the_middle_of_two_is_none_and_is_said_so() -> None:
    two = xs(("cup-red", 0.3), ("cup-blue", 0.6))
    g = ground(belief(kind="cup", position="middle"), "pick", two)
    assert g.status == "no_match"
    assert g.message == "I see no cup in the middle. On the table: a red cup and a blue cup."


def test_position_agreement_is_the_probability_of_each_reading() -> None:
    # p(left) 0.6, p(none) 0.3, p(right) 0.1 over three cups: the leftmost agrees with
    # "left" and "none" (0.9), the rightmost with "right" and "none" (0.4), the inner one
    # with "none" alone (0.3)
    b = belief(kind="cup", position={"left": 0.6, "none": 0.3, "right": 0.1})
    fits = with_position(b, sorted(THREE_CUPS[:3], key=lambda s: s.x), {"cup-blue": 1.0,
                         "cup-green": 1.0, "cup-red": 1.0})  # fmt: skip
    assert fits == pytest.approx({"cup-blue": 0.9, "cup-green": 0.3, "cup-red": 0.4})


def test_an_object_below_the_winner_floor_is_no_rival_for_the_position() -> None:
    # the blue cup fits at WINNER_FLOOR (a rival) or just below it (not one): the red cup
    # is then the leftmost of the rivals or not
    b = belief(kind="cup", position="left")
    order = xs(("cup-blue", 0.1), ("cup-red", 0.5))
    at = with_position(b, order, {"cup-blue": WINNER_FLOOR, "cup-red": 1.0})
    below = with_position(b, order, {"cup-blue": WINNER_FLOOR - 1e-9, "cup-red": 1.0})
    assert at["cup-red"] == 0.0
    assert below["cup-red"] == 1.0


def test_a_pour_that_says_no_amount_pours_everything_and_some_needs_its_floor() -> None:
    table = seen("cup-red", "bowl-small-round-red")

    def amount(q: dict[str, float] | str) -> str | None:
        return ground(belief(kind="bowl", quantity=q), "pour", table).quantity

    assert amount("none") == "all"  # "pour it into the red bowl"
    # an unseen amount word: most of the mass on "none", "some" far above "all"
    assert amount({"some": 0.3, "all": 0.01, "none": 0.69}) == "some"
    assert amount({"some": 0.03, "all": 0.0, "none": 0.97}) == "some"  # the floor: 0.03
    assert amount({"some": 0.0299, "all": 0.0, "none": 0.9701}) == "all"
    assert amount({"some": 0.4, "all": 0.4, "none": 0.2}) == "all"  # not more than all
    assert amount({"some": 0.41, "all": 0.4, "none": 0.19}) == "some"

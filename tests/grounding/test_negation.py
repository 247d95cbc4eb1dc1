"""Grounding a sentence that excludes a feature ("the cup that is not green"): an object
agrees when it lacks the value named; hand-built beliefs, fits computed by hand from

    agree_f(o) = (1 - n) P(f in {f(o), none}) + n (1 - P(f = f(o)))   n = P(negated = f)
"""

from __future__ import annotations

import pytest
from tests.grounding.test_resolve import belief, seen

from langpolicy.grounding.parser import SlotBelief
from langpolicy.grounding.resolve import excluded, fit, ground
from langpolicy.sim.objects import object_class


def test_a_negated_colour_fits_every_other_colour_and_not_the_one_named() -> None:
    b = belief("grab the cup that is not green", kind="cup", color="green", negated="color")
    assert fit(b, object_class("cup-red")) == pytest.approx(1.0)
    assert fit(b, object_class("cup-green")) == pytest.approx(0.0)


def test_a_half_read_negation_weighs_both_readings() -> None:
    b = belief(kind="cup", color={"green": 0.8, "none": 0.2}, negated={"color": 0.5, "none": 0.5})
    # red: 0.5 * (0 + 0.2) + 0.5 * (1 - 0) = 0.6; green: 0.5 * (0.8 + 0.2) + 0.5 * (1 - 0.8)
    assert fit(b, object_class("cup-red")) == pytest.approx(0.6)
    assert fit(b, object_class("cup-green")) == pytest.approx(0.6)
    sure = belief(kind="cup", color={"green": 0.8, "none": 0.2}, negated="color")
    assert fit(sure, object_class("cup-green")) == pytest.approx(0.2)


def test_a_not_split_between_two_features_is_decided_by_the_one_above_half() -> None:
    # "the blue bowl that is not round": the parser spread its "not" over shape and colour
    split = {"shape": 0.64, "color": 0.22, "none": 0.14}
    b = belief(kind="bowl", color="blue", shape="round", negated=split)
    assert fit(b, object_class("bowl-large-square-blue")) == pytest.approx(1.0)
    assert fit(b, object_class("bowl-large-round-blue")) == pytest.approx(0.0)
    assert excluded(split) == {"shape": 1.0, "color": 0.0, "none": 0.0}
    # at half, or leaning to no negation, the belief is weighed as it is (the test above)
    for kept in ({"shape": 0.5, "color": 0.3, "none": 0.2}, {"none": 0.6, "shape": 0.4}):
        assert excluded(kept) == kept


def test_the_other_cup_of_two_is_taken() -> None:
    g = ground(
        belief("grab the cup that is not green", kind="cup", color="green", negated="color"),
        "pick",
        seen("cup-green", "cup-blue", "bowl-small-round-green"),
    )
    assert (g.status, g.target) == ("ok", "cup-blue")
    assert g.instruction == "grab the blue cup"


def test_two_others_are_ambiguous_and_none_is_no_match_saying_what_was_excluded() -> None:
    b = belief("grab the cup that is not green", kind="cup", color="green", negated="color")
    g = ground(b, "pick", seen("cup-red", "cup-green", "cup-blue"))
    assert g.status == "ambiguous" and set(g.matches) == {"cup-red", "cup-blue"}
    assert g.message == "Which cup do you mean, the red one or the blue one?"
    g = ground(b, "pick", seen("cup-green", "bowl-small-round-red"))
    assert g.status == "no_match"
    assert g.message == "I see no cup that is not green. On the table: a green cup."


def test_a_negated_size_keeps_the_bowls_of_the_other_size() -> None:
    b = belief("pour it into the bowl that isn't large", kind="bowl", size="large",
               negated="size", quantity="all")  # fmt: skip
    table = seen("cup-red", "bowl-large-round-blue", "bowl-small-square-yellow")
    g = ground(b, "pour", table)
    assert (g.status, g.target, g.quantity) == ("ok", "bowl-small-square-yellow", "all")


def test_excluding_a_feature_the_object_lacks_excludes_nothing() -> None:
    b = belief(kind="cup", size="small", negated="size")  # cups have no size
    assert fit(b, object_class("cup-blue")) == pytest.approx(1.0)


def test_a_negated_colour_word_read_by_the_survey_excludes_every_colour_it_names() -> None:
    b = belief("the bowl that is not salmon", kind="bowl", color={"red": 0.5, "pink": 0.5},
               negated="color")  # fmt: skip
    salmon = SlotBelief(b.text, b.probs, {**b.words, "color": "salmon"}, "salmon", ("red", "pink"))
    assert fit(salmon, object_class("bowl-small-round-pink")) == 0.0
    assert fit(salmon, object_class("bowl-small-round-red")) == 0.0
    assert fit(salmon, object_class("bowl-small-round-green")) == pytest.approx(1.0)
    g = ground(salmon, "pour", seen("bowl-small-round-red"))
    assert g.message.startswith("I see no bowl that is not salmon.")


def test_a_negation_with_no_value_read_asks_for_the_rest_and_excludes_nothing() -> None:
    """The negated slot says "color" but the colour slot read none: nothing is excluded, and
    the message names no excluded value; a size said beside it still shows."""
    b = belief("grab the cup that is not", kind="cup", negated="color")
    assert fit(b, object_class("cup-green")) == pytest.approx(1.0)
    bowl = belief(kind="bowl", size="small", shape="square", negated="color")
    g = ground(bowl, "pour", seen("cup-red", "bowl-large-round-blue"))
    assert g.message.startswith("I see no small square bowl. On the table:")
    said = belief(kind="bowl", size="large", color="blue", negated="color")
    g = ground(said, "pour", seen("cup-red", "bowl-large-round-blue"))
    assert g.message.startswith("I see no large bowl that is not blue. On the table:")

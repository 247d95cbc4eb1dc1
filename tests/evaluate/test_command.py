"""The lines `langpolicy run` prints about where the attention went."""

from __future__ import annotations

from langpolicy.evaluate.command import CLEAR_ATTENTION, attention_line


def test_a_clear_attention_names_its_object() -> None:
    top, line = attention_line("pick", {"cup-red": 0.9, "cup-blue": 0.1})
    assert top == "cup-red" and line == "pick: attended to cup-red (0.90)"


def test_a_spread_attention_is_reported_and_a_committing_policy_says_where_it_went() -> None:
    spread = {"cup-blue": 0.40, "cup-red": 0.57, "bowl-small-round-blue": 0.03}
    assert max(spread.values()) < CLEAR_ATTENTION
    top, line = attention_line("pick", spread)
    assert top == "cup-red"
    assert line == (
        "pick: ambiguous or matching no object clearly - attention spread over "
        "cup-red (0.57), cup-blue (0.40), bowl-small-round-blue (0.03)"
    )
    _, committed = attention_line("pick", spread, committed=True)
    assert committed == line + "; the robot went for cup-red, the most attended"

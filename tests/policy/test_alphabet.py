"""PayAttention!'s keyword parser maps sentences onto the fixed alphabet."""

from __future__ import annotations

import torch

from langpolicy.lang.vocabulary import HELDOUT_WORDS
from langpolicy.policy.variants.alphabet import KEYWORDS, SYMBOLS, describe, parse, symbol_table


def test_the_alphabet_has_fifteen_symbols_in_six_groups() -> None:
    assert len(SYMBOLS) == 15
    assert {s.split("=")[0] for s in SYMBOLS} == {
        "action", "object", "color", "size", "shape", "quantity",
    }  # fmt: skip


def test_a_pour_sentence_gives_its_action_object_features_and_quantity() -> None:
    z = parse("pour a little into the small crimson square dish")
    assert describe(z) == [
        "action=pour", "object=bowl", "color=red", "size=small", "shape=square", "quantity=some",
    ]  # fmt: skip
    assert describe(parse("dump the entire contents into the big round basin")) == [
        "action=pour", "object=bowl", "size=large", "shape=round", "quantity=all",
    ]  # fmt: skip
    assert describe(parse("grab the green mug")) == ["action=pick", "object=cup", "color=green"]


def test_held_out_and_unknown_words_are_outside_the_alphabet() -> None:
    single = [w for w in HELDOUT_WORDS if " " not in w]
    assert len(single) > 10 and not set(single) & set(KEYWORDS)
    # a held-out phrase may share words with training ones ("all its contents")
    assert describe(parse("pour all its contents")) == ["action=pour", "quantity=all"]
    assert describe(parse("snatch the maroon teacup")) == []
    assert describe(parse("")) == []


def test_the_symbol_table_has_a_row_per_word_and_none_for_padding() -> None:
    table = symbol_table(["red", "the", "bowl"])
    assert table.shape == (4, 15)
    assert table[0].sum() == 0 and table[2].sum() == 0
    assert describe(table[1]) == ["color=red"] and describe(table[3]) == ["object=bowl"]
    assert table.dtype == torch.float32

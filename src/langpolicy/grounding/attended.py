"""Which word of a sentence a slot attended: the parser's attention is over MiniLM's word
pieces, and messages ("I see no *purple* cup") and the unseen-word readers need whole
words."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Final

import numpy as np


def sentence_tokens(texts: Sequence[str]) -> list[list[str]]:
    """MiniLM's word pieces of each text, [CLS] and [SEP] included, as the parser saw them."""
    from langpolicy.lang.encoders import _minilm

    tokenizer, _ = _minilm()
    enc = tokenizer(list(texts), padding=True, truncation=True, max_length=64)
    return [tokenizer.convert_ids_to_tokens(ids) for ids in enc["input_ids"]]


ARTICLES: Final[frozenset[str]] = frozenset({"the", "a", "an"})
"""Words that name nothing: the kind slot's word is the most attended token outside them
("pick up the feather" attended "the"; docs/grounding.md)."""


def attended_word(
    tokens: list[str], weights: np.ndarray, skip: frozenset[str] = frozenset()
) -> str:
    """The whole word (word pieces joined) around the most attended token not in `skip`."""
    order = np.argsort(-weights[: len(tokens)], kind="stable")
    j = next((int(k) for k in order if tokens[k] not in skip), int(order[0]))
    start = j
    while start > 0 and tokens[start].startswith("##"):
        start -= 1
    end = j + 1
    while end < len(tokens) and tokens[end].startswith("##"):
        end += 1
    return "".join(t.removeprefix("##") for t in tokens[start:end])

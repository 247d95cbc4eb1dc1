"""A keyword parser: a sentence -> multi-hot symbols of a fixed alphabet (PayAttention!'s input)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Final

import numpy as np
import torch

from langpolicy.constants import BOWL_COLORS, BOWL_SHAPES, BOWL_SIZES, QUANTITIES
from langpolicy.lang.tokenize import tokenize
from langpolicy.lang.vocabulary import (
    BOWL_NOUNS,
    COLOR_WORDS,
    CUP_NOUNS,
    PICK_VERBS,
    POUR_VERBS,
    QUANTITY_WORDS,
    SHAPE_WORDS,
    SIZE_WORDS,
    SynonymClass,
)

GROUPS: Final[dict[str, tuple[str, ...]]] = {
    "action": ("pick", "pour"),
    "object": ("cup", "bowl"),
    "color": BOWL_COLORS,  # the cups' colours are a subset
    "size": BOWL_SIZES,
    "shape": BOWL_SHAPES,
    "quantity": QUANTITIES,
}
SYMBOLS: Final[tuple[str, ...]] = tuple(f"{g}={v}" for g, vs in GROUPS.items() for v in vs)
"""The fixed alphabet: 15 symbols, e.g. "color=red"."""
STOPWORDS: Final[frozenset[str]] = frozenset({"a", "an", "the", "of", "it", "its"})
"""Words of the quantity phrases that say nothing about the quantity."""


def _classes() -> list[tuple[str, SynonymClass]]:
    out: list[tuple[str, SynonymClass]] = [
        ("action=pick", PICK_VERBS),
        ("action=pour", POUR_VERBS),
        ("object=cup", CUP_NOUNS),
        ("object=bowl", BOWL_NOUNS),
    ]
    for group, table in (("color", COLOR_WORDS), ("size", SIZE_WORDS), ("shape", SHAPE_WORDS)):
        out += [(f"{group}={value}", cls) for value, cls in table.items()]
    out += [(f"quantity={value}", cls) for value, cls in QUANTITY_WORDS.items()]
    return out


def _keywords() -> dict[str, int]:
    """Token -> symbol index, from the training synonyms only (held-out words stay unknown:
    the alphabet is fixed before training). A token naming two symbols is dropped."""
    seen: dict[str, set[int]] = {}
    for symbol, cls in _classes():
        for phrase in cls.words:
            for token in tokenize(phrase):
                if token not in STOPWORDS:
                    seen.setdefault(token, set()).add(SYMBOLS.index(symbol))
    return {t: next(iter(s)) for t, s in seen.items() if len(s) == 1}


KEYWORDS: Final[dict[str, int]] = _keywords()


def parse_tokens(tokens: Iterable[str]) -> np.ndarray:
    """Tokens -> (S,) float32 multi-hot over SYMBOLS (every keyword found counts)."""
    z = np.zeros(len(SYMBOLS), dtype=np.float32)
    for token in tokens:
        k = KEYWORDS.get(token)
        if k is not None:
            z[k] = 1.0
    return z


def parse(sentence: str) -> np.ndarray:
    """A sentence -> (S,) float32 multi-hot over SYMBOLS."""
    return parse_tokens(tokenize(sentence))


def symbol_table(vocab: Sequence[str]) -> torch.Tensor:
    """(V + 1, S) float: row i = the symbols of word id i (row 0, padding: none)."""
    rows = [np.zeros(len(SYMBOLS), dtype=np.float32)] + [parse_tokens([w]) for w in vocab]
    return torch.as_tensor(np.stack(rows))


def describe(z: np.ndarray | torch.Tensor) -> list[str]:
    """The symbols a multi-hot vector holds (for debugging and docs)."""
    values = np.asarray(z, dtype=np.float32).reshape(-1)
    return [s for s, v in zip(SYMBOLS, values, strict=True) if v > 0]

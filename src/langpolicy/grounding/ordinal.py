"""Counting from a side: "the second bowl from the left", "the 3rd cup on the right".

The parser's position slot says which side (left, right); the count is a closed class of
words, read here by the word itself. A sentence with no count word, or with "first", counts
1: the leftmost or rightmost, as the position slot alone means. `grounding.resolve.
with_position` takes the k-th of the objects the rest of the sentence fits, from that side.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from types import MappingProxyType
from typing import Final

ORDINALS: Final[Mapping[str, int]] = MappingProxyType(
    {
        "first": 1, "1st": 1, "second": 2, "2nd": 2, "third": 3, "3rd": 3, "fourth": 4,
        "4th": 4, "fifth": 5, "5th": 5, "sixth": 6, "6th": 6,
    }
)  # fmt: skip
"""Count words and the place they count to (a scene holds at most six objects)."""
ORDINAL_NAMES: Final[Mapping[int, str]] = MappingProxyType(
    {n: word for word, n in ORDINALS.items() if word.isalpha()}
)
"""The place -> its count word, for messages ("I see no third cup from the left")."""
FRACTION_BEFORE: Final[frozenset[str]] = frozenset({"a", "an", "one", "two"})
"""A count word after these is a share of the cup ("pour a third into ..."), not a place."""
_COUNT: Final[re.Pattern[str]] = re.compile(
    r"(?<![\w])(" + "|".join(sorted(ORDINALS, key=len, reverse=True)) + r")(?![\w])",
    re.IGNORECASE,
)


def rank_said(text: str) -> int:
    """The place the sentence counts to (its first count word that is not a share of the
    cup), 1 when it says none."""
    for m in _COUNT.finditer(text):
        before = text[: m.start()].split()
        if not before or before[-1].lower() not in FRACTION_BEFORE:
            return ORDINALS[m.group(1).lower()]
    return 1

"""Typing slips read as the one known word they are a slip from: "grab the grene cup".

A misspelt word is outside the parser's vocabulary and MiniLM splits it into pieces that say
little ("grene" -> "gr ##ene"), so the parser reads no colour and the grounder asks which
cup was meant. A person reads it as "green" because it is one keystroke from a word they
expect ("gren" is one from "green" and one from "grey", and is not read).
The rule here is that person's: a sentence word is replaced by a known word when

- it is not in the parser's vocabulary (`Grounder.vocabulary`),
- it is not a word of its own: MiniLM's WordPiece vocabulary does not hold it whole (so
  "glue", "link" and "wink" stay as they are, while "gren", "yelow", "bowel" and "cupp" are
  read again),
- both it and the known word have at least `MIN_LENGTH` letters, and
- exactly one known word is one edit away (a letter inserted, deleted or replaced, or two
  neighbours swapped: the Damerau-Levenshtein distance 1); with two or more the slip is not
  read, since guessing between them is what the grounder must not do.

What the reading changed is kept (`Correction`) and reported with the grounding.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Final

MIN_LENGTH: Final[int] = 4
"""Shorter words are one edit from too many others ("red" from "rod", "bed", "rid")."""
_WORD: Final[re.Pattern[str]] = re.compile(r"[A-Za-z]+")


@dataclass(frozen=True)
class Correction:
    """`word` (as typed, lower-cased) was read as the known word `reading`."""

    word: str
    reading: str


def one_edit(a: str, b: str) -> bool:
    """Whether `a` and `b` differ by exactly one insertion, deletion, replacement or swap of
    two neighbouring letters (Damerau-Levenshtein distance 1)."""
    if a == b or abs(len(a) - len(b)) > 1:
        return False
    if len(a) > len(b):
        a, b = b, a
    i = next((k for k in range(len(a)) if a[k] != b[k]), len(a))
    if len(a) < len(b):  # one letter inserted into `a` at i
        return a[i:] == b[i + 1 :]
    if a[i + 1 :] == b[i + 1 :]:  # replaced at i
        return True
    swapped = i + 1 < len(a) and a[i] == b[i + 1] and a[i + 1] == b[i]
    return swapped and a[i + 2 :] == b[i + 2 :]


class Speller:
    """Reads the typing slips of a sentence against a vocabulary of known words."""

    def __init__(self, vocabulary: Iterable[str], is_word: Callable[[str], bool]) -> None:
        """`vocabulary`: the known words; `is_word(w)`: whether `w` is a word of its own
        (MiniLM's WordPiece vocabulary holds it whole), which is never read as a slip."""
        self.vocabulary = frozenset(vocabulary)
        self._targets = tuple(sorted(w for w in self.vocabulary if len(w) >= MIN_LENGTH))
        self.is_word = is_word

    def reading(self, word: str) -> str | None:
        """The known word that `word` is a slip from, or None (known already, a word of its
        own, too short, or no single known word one edit away)."""
        word = word.lower()
        if not self._targets or len(word) < MIN_LENGTH or word in self.vocabulary:
            return None
        if self.is_word(word):
            return None
        near = [t for t in self._targets if one_edit(word, t)]
        return near[0] if len(near) == 1 else None

    def correct(self, text: str) -> tuple[str, tuple[Correction, ...]]:
        """`text` with each slip replaced by its reading (lower-cased where replaced; the
        rest as it was), and what was replaced, in sentence order."""
        corrections: list[Correction] = []

        def replace(m: re.Match[str]) -> str:
            reading = self.reading(m.group(0))
            if reading is None:
                return m.group(0)
            corrections.append(Correction(m.group(0).lower(), reading))
            return reading

        fixed = _WORD.sub(replace, text)
        return fixed, tuple(corrections)

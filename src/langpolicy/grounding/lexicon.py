"""Size and shape words the parser never saw, read by the known word they lie nearest to.

A parser trained on "large", "huge", "round" and "circular" reads a word outside its corpus
by the luck of its seed, and most often as saying nothing: "the cylindrical bowl" then fits
a square bowl too. MiniLM places such words beside their synonyms, word by word. Each
sentence word outside the parser's vocabulary (`Grounder.vocabulary`) is compared, by the
cosine of MiniLM's layer-1 word vectors (`lang.encoders.minilm_word_vectors`), with every
word of that vocabulary:

    w* = argmax_{v in vocabulary} cos(x_word, x_v)

and when w* is a size or shape word of the parser's corpus (`lexicon_labels`) with
cos >= `MIN_COSINE`, the word says that value: "miniature" lies nearest "mini", "oval"
nearest "round", "cubic" nearest "square". Any other nearest word (a verb, a quantity word,
"carefully") leaves the parser's reading as it is. Colour words are read by the colour
survey instead (`grounding.colors`), and nouns to the noun classifier on MiniLM's last
layer (`grounding.noun_kind`): on the validation
words, nearest neighbours put the size and shape adjectives with their class in 5 of 6
("undersized" fell nearest a verb) but the nouns in 2 of 4 ("flask" beside the bowls,
"pot" beside the cups); docs/grounding.md has the measurement.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np

from langpolicy.lang.encoders import cached_word_vectors, unit_rows
from langpolicy.lang.slot_words import PARSER_WORDS
from langpolicy.lang.vocabulary import SHAPE_WORDS, SIZE_WORDS

LEXICON_LAYER: Final[int] = 1
"""MiniLM layer of the word vectors. Layer 1 put the validation adjectives with their class
as often as layer 3 and more often than layer 6 ("wee", "cubic" fall nearest a filler
there)."""
MIN_COSINE: Final[float] = 0.45
"""An unknown word says the nearest known word's value only when their cosine is at least
this (chosen on the validation words: docs/grounding.md)."""


@dataclass(frozen=True)
class LexiconReading:
    """One unknown word and what it says: `slot` ("size" or "shape") takes `value`, because
    it lies nearest the known word `nearest` (cosine `cosine`)."""

    word: str
    slot: str
    value: str
    nearest: str
    cosine: float


def lexicon_labels() -> dict[str, tuple[str, str]]:
    """Single training words of the parser's size and shape classes -> (slot, value)."""
    labels: dict[str, tuple[str, str]] = {}
    for slot, table in (("size", SIZE_WORDS), ("shape", SHAPE_WORDS)):
        for value, cls in table.items():
            for word in (*cls.words, *PARSER_WORDS.get(value, ())):
                if " " not in word:
                    labels[word] = (slot, value)
    return labels


class Lexicon:
    """The parser's vocabulary as MiniLM word vectors, for reading the words outside it."""

    def __init__(
        self,
        vocabulary: frozenset[str],
        min_cosine: float = MIN_COSINE,
        embed: Callable[[tuple[str, ...]], np.ndarray] | None = None,
    ) -> None:
        """`embed`: words (N,) -> vectors (N, D); MiniLM's layer-1 word vectors when None."""
        self.words: tuple[str, ...] = tuple(sorted(vocabulary))
        self.min_cosine = min_cosine
        self.embed = embed if embed is not None else _word_vectors
        labels = lexicon_labels()
        # a word used in other senses too ("little" in "a little") is still a size word:
        # the parser reads the known word itself in context; only unknown words come here
        self.labels: Mapping[str, tuple[str, str]] = {
            w: labels[w] for w in self.words if w in labels
        }
        self._vectors: np.ndarray | None = None

    def _known(self) -> np.ndarray:
        """(V, 384) unit vectors of the vocabulary, computed on first use."""
        if self._vectors is None:
            self._vectors = unit_rows(self.embed(self.words))
        return self._vectors

    def read(self, words: Sequence[str]) -> list[LexiconReading]:
        """What each of `words` (words outside the vocabulary) says, for those that say a
        size or shape; in the order given."""
        if not words or not self.labels:
            return []
        unknown = unit_rows(self.embed(tuple(words)))
        cos = unknown @ self._known().T  # (N, V)
        out = []
        for i, word in enumerate(words):
            j = int(np.argmax(cos[i]))
            nearest = self.words[j]
            label = self.labels.get(nearest)
            if label is not None and float(cos[i, j]) >= self.min_cosine:
                out.append(LexiconReading(word, label[0], label[1], nearest, float(cos[i, j])))
        return out


def _word_vectors(words: tuple[str, ...]) -> np.ndarray:
    """(N, 384) layer-1 vectors, cached per process."""
    return cached_word_vectors(words, LEXICON_LAYER)

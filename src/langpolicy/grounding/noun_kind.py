"""Whether a noun the parser never saw can name a cup or a bowl: "pick up the candle".

The parser's kind slot reads a new noun by a handful of lexical features of MiniLM's first
layer, and seldom as another object: before this reader, "pick up the candle" picked the one
cup on the table. MiniLM's last layer, the sentence-transformer's output, places a word by
what it means, so a linear classifier on it, trained on a hundred labelled nouns, reads nouns
no list holds (docs/grounding.md, "Things that are neither a cup nor a bowl"):

    P(container | w) = sigmoid(a . x_w + b)

x_w the unit layer-6 vector of the word alone (`lang.encoders.minilm_word_vectors`), (a, b)
fit by L2-regularised logistic regression with balanced classes,

    min_{a,b}  1/2 |a|^2 + C sum_i s_i log(1 + exp(-y_i (a . x_i + b))),

on the corpus's cup and bowl nouns and `lang.noun_words.CONTAINER_EXAMPLES` (y = +1) and
its other nouns and `THING_EXAMPLES` (y = -1); s_i weighs each class to half the total. A
word with P(container) < `THRESHOLD` names something that is neither, and the sentence is
refused ("I can only pick up a cup, not a candle"); above it the word keeps the unseen-noun
rule of `grounding.resolve.fit` (either kind, the sub-task decides). The fit is
deterministic (L-BFGS from zero) and takes milliseconds once the 105 words are encoded.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Final

import numpy as np
from scipy.optimize import minimize

from langpolicy.errors import InvalidInputError
from langpolicy.lang.encoders import cached_word_vectors, unit_rows
from langpolicy.lang.noun_words import CONTAINER_EXAMPLES, THING_EXAMPLES
from langpolicy.lang.slot_words import OTHER_NOUNS, PARSER_WORDS
from langpolicy.lang.vocabulary import BOWL_NOUNS, CUP_NOUNS

NOUN_LAYER: Final[int] = 6
"""MiniLM layer of the word vectors: on the validation nouns the last layer separated
containers from other things best (docs/grounding.md)."""
REGULARISATION: Final[float] = 30.0
"""C above. With THRESHOLD, chosen on the validation nouns (`lang.noun_words.
NOUN_KIND_VALIDATION`): of C in 1, 3, 10, 30, 100, each with the largest threshold on a 0.05
grid that refuses none of the validation cups and bowls, the pair that refuses the most
validation things (18 of 20; docs/grounding.md)."""
THRESHOLD: Final[float] = 0.10
"""A word names another thing below this P(container) (see REGULARISATION)."""

Embed = Callable[[Sequence[str]], np.ndarray]
"""Words (N,) -> vectors (N, D)."""


def _layer_vectors(words: Sequence[str]) -> np.ndarray:
    return cached_word_vectors(words, NOUN_LAYER)


@dataclass(frozen=True)
class NounKinds:
    """A fit classifier: `weights` (D,) and `bias` over unit word vectors from `embed`, and
    the words it was fit on (`labels`: word -> is a container), whose label stands over the
    line's reading: "plate" is a labelled thing that the line puts at P = 0.11, beside
    "dish"."""

    weights: np.ndarray
    bias: float
    threshold: float = THRESHOLD
    embed: Embed = _layer_vectors
    labels: Mapping[str, bool] = field(default_factory=dict)

    @classmethod
    def fit(
        cls,
        containers: Sequence[str],
        things: Sequence[str],
        embed: Embed = _layer_vectors,
        c: float = REGULARISATION,
        threshold: float = THRESHOLD,
    ) -> NounKinds:
        """Fit on labelled words; both lists must be non-empty and share no word."""
        if not containers or not things:
            raise InvalidInputError("the noun classifier needs container and thing examples")
        both = set(containers) & set(things)
        if both:
            raise InvalidInputError(f"words labelled both ways: {sorted(both)}")
        x = unit_rows(embed([*containers, *things])).astype(np.float64)  # (N, D)
        y = np.r_[np.ones(len(containers)), -np.ones(len(things))]
        s = np.where(y > 0, len(y) / (2 * len(containers)), len(y) / (2 * len(things)))

        def loss(theta: np.ndarray) -> tuple[float, np.ndarray]:
            a, b = theta[:-1], theta[-1]
            m = y * (x @ a + b)  # (N,) margins
            value = 0.5 * a @ a + c * float(s @ np.logaddexp(0.0, -m))
            g = -c * s * y * _sigmoid(-m)  # d loss / d (x a + b), per word
            return value, np.r_[a + x.T @ g, g.sum()]

        res = minimize(loss, np.zeros(x.shape[1] + 1), jac=True, method="L-BFGS-B")
        labels = {**dict.fromkeys(containers, True), **dict.fromkeys(things, False)}
        return cls(res.x[:-1], float(res.x[-1]), threshold, embed, labels)

    def container_probability(self, words: Sequence[str]) -> np.ndarray:
        """(N,) P(container) of each word."""
        if not words:
            return np.zeros(0)
        return _sigmoid(unit_rows(self.embed(words)).astype(np.float64) @ self.weights + self.bias)

    def read(self, words: Sequence[str]) -> list[NounReading]:
        """Each word's P(container) and whether it names something that is neither a cup
        nor a bowl; a word the classifier was fit on keeps its label."""
        p = self.container_probability(words)
        return [
            NounReading(w, float(q), not self.labels[w] if w in self.labels else q < self.threshold)
            for w, q in zip(words, p, strict=True)
        ]


@dataclass(frozen=True)
class NounReading:
    """One word as the classifier reads it."""

    word: str
    container: float
    """P(container | word)."""
    thing: bool
    """The word names something that is neither a cup nor a bowl."""


def _sigmoid(z: np.ndarray) -> np.ndarray:
    return np.exp(-np.logaddexp(0.0, -z))


def examples() -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The classifier's labelled words: (containers, things)."""
    containers = (
        *CUP_NOUNS.words,
        *PARSER_WORDS["cup"],
        *BOWL_NOUNS.words,
        *PARSER_WORDS["bowl"],
        *CONTAINER_EXAMPLES,
    )
    return containers, (*OTHER_NOUNS.words, *THING_EXAMPLES)


@functools.cache
def default_noun_kinds() -> NounKinds:
    """The classifier on `examples()` and MiniLM, fit once a process."""
    return NounKinds.fit(*examples())

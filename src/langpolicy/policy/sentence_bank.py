"""The training sentences a policy keeps, and the snap of a new sentence's s onto them."""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Final, Protocol

import torch

from langpolicy.errors import InvalidInputError
from langpolicy.lang.tokenize import tokenize
from langpolicy.policy.attention import SemanticModule
from langpolicy.policy.language import WordTable
from langpolicy.policy.normalize import Normalizer

SNAP_NEIGHBOURS: Final[int] = 4
"""A snapped s is the mean of this many nearest training sentences' s. On the shipped
ensemble, 100 validation scenes with held-out synonyms: seq 0.74 with 1, 0.78 with 4, 0.75
with 12 (docs/policy.md)."""


class Encoder(Protocol):
    """What the bank reads s with: the policy's words, semantic model and device."""

    words: WordTable
    normalizer: Normalizer
    semantic: SemanticModule


class SentenceBank:
    """The distinct training sentences, their words, and (per policy weights) their s.

    `snap(policy, sentence, s)`: s itself when every word of the sentence was trained on,
    otherwise the mean s of the SNAP_NEIGHBOURS nearest training sentences by cosine. The
    embeddings are computed on first use and kept until `forget()` (the weights changed).
    """

    def __init__(self, sentences: Sequence[str]) -> None:
        self.sentences = tuple(dict.fromkeys(sentences))
        with warnings.catch_warnings():  # training sentences were made to fit
            warnings.simplefilter("ignore")
            self.words = frozenset(w for t in self.sentences for w in tokenize(t))
        self._s: torch.Tensor | None = None  # (N, S)

    def __len__(self) -> int:
        return len(self.sentences)

    def forget(self) -> None:
        self._s = None

    def has_new_words(self, sentence: str) -> bool:
        with warnings.catch_warnings():  # a long sentence was warned about where it was read
            warnings.simplefilter("ignore")
            return any(w not in self.words for w in tokenize(sentence))

    @torch.no_grad()
    def embeddings(self, policy: Encoder) -> torch.Tensor:
        """s of every bank sentence under `policy`'s sentence GRU: (N, S)."""
        if self._s is None:
            dev = policy.normalizer.low.device
            ids, mask = (t.to(dev) for t in policy.words.ids(list(self.sentences)))
            self._s = policy.semantic.sentence(policy.words(ids), mask)
        return self._s

    @torch.no_grad()
    def snap(self, policy: Encoder, sentence: str, s: torch.Tensor) -> torch.Tensor:
        """s (1, S) -> the s the controller reads (1, S)."""
        if not self.sentences:
            raise InvalidInputError(
                "snap_sentence is on but the policy holds no training sentences; export it "
                "with `langpolicy policy export ... --sentence-bank DATA_DIR`"
            )
        if not self.has_new_words(sentence):
            return s
        bank = self.embeddings(policy)
        sim = torch.nn.functional.cosine_similarity(bank, s, dim=-1)  # (N,)
        nearest = sim.topk(min(SNAP_NEIGHBOURS, len(bank))).indices
        return bank[nearest].mean(dim=0, keepdim=True)

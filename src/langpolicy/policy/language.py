"""The policy's word table: token ids -> word vectors V (frozen MiniLM / GloVe, or trained)."""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np
import torch
from torch import nn

from langpolicy.errors import InvalidInputError, unknown
from langpolicy.lang.encoders import ENCODERS, MINILM_LAYERS, load_glove, minilm_word_vectors
from langpolicy.lang.tokenize import tokenize

MAX_WORDS = 15
PAD = 0
"""Row 0: padding and unknown words (masked)."""


class WordTable(nn.Module):
    """Maps sentences to (B, L) ids and ids to (B, L, d) vectors; row 0 is padding.

    Frozen encoders (MiniLM, GloVe) fill rows from the pretrained vectors; MiniLM can add
    rows for words first met at run time (`extend`), since it has a vector for any word.
    """

    def __init__(self, encoder: str, vocab: Sequence[str], dim: int) -> None:
        super().__init__()
        if encoder not in ENCODERS:
            raise unknown("encoder", encoder, ENCODERS)
        self.encoder = encoder
        self.vocab = list(vocab)
        self.index = {w: i + 1 for i, w in enumerate(self.vocab)}
        self.dim = dim
        self.embedding = nn.Embedding(len(self.vocab) + 1, dim, padding_idx=PAD)
        self.embedding.weight.requires_grad_(encoder == "trainable")

    @classmethod
    def build(
        cls, encoder: str, words: Sequence[str], glove_path: str | None = None, dim: int = 50
    ) -> WordTable:
        """A table over `words` (the training vocabulary), filled from the encoder."""
        vocab = sorted(set(words))
        if encoder in MINILM_LAYERS:
            vectors = minilm_word_vectors(vocab, layer=MINILM_LAYERS[encoder])
            table = cls(encoder, vocab, vectors.shape[1])
        elif encoder == "glove":
            if glove_path is None:
                raise InvalidInputError("encoder 'glove' needs glove_path (a GloVe text file)")
            glove = load_glove(glove_path, vocab)
            vocab = [w for w in vocab if w in glove]  # words GloVe lacks stay unknown
            gdim = len(next(iter(glove.values())))
            vectors = np.stack([glove[w] for w in vocab]) if vocab else np.zeros((0, gdim))
            table = cls(encoder, vocab, gdim)
        else:
            return cls(encoder, vocab, dim)
        with torch.no_grad():
            table.embedding.weight[1:] = torch.as_tensor(vectors, dtype=torch.float32)
        return table

    def extend(self, words: Sequence[str]) -> None:
        """Add rows for new words (MiniLM only: the others cannot know them)."""
        new = [w for w in dict.fromkeys(words) if w not in self.index]
        if not new or self.encoder not in MINILM_LAYERS:
            return
        layer = MINILM_LAYERS[self.encoder]
        vectors = torch.as_tensor(minilm_word_vectors(new, layer=layer), dtype=torch.float32)
        old = self.embedding.weight.detach()
        weight = torch.cat([old, vectors.to(old.device)])
        self.embedding = nn.Embedding.from_pretrained(weight, freeze=True, padding_idx=PAD)
        for w in new:
            self.vocab.append(w)
            self.index[w] = len(self.vocab)

    def ids(
        self,
        sentences: Sequence[str],
        max_words: int = MAX_WORDS,
        extend: bool = False,
        warn: bool = False,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Sentences -> ids (B, L) long and mask (B, L) bool; unknown words are masked."""
        token_lists = []
        for text in sentences:
            with warnings.catch_warnings():
                if not warn:  # training data was made to fit; run time gets the warning
                    warnings.simplefilter("ignore")
                token_lists.append(tokenize(text, max_words))
        if extend:
            self.extend([t for toks in token_lists for t in toks])
        ids = torch.zeros(len(sentences), max_words, dtype=torch.long)
        for b, toks in enumerate(token_lists):
            for j, tok in enumerate(toks):
                ids[b, j] = self.index.get(tok, PAD)
        return ids, ids != PAD

    def forward(self, ids: torch.Tensor) -> torch.Tensor:
        return self.embedding(ids)  # (B, L, d)

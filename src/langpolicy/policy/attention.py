"""Semantic model: sentence embedding s, attention over candidates, task embedding e (3.2)."""

from __future__ import annotations

import torch
from torch import nn

from langpolicy.policy.config import PolicyConfig


class GatedTanh(nn.Module):
    """f_a(x) = tanh(W x + b) * sigmoid(W' x + b') (the gated hyperbolic tangent)."""

    def __init__(self, n_in: int, n_out: int) -> None:
        super().__init__()
        self.lin = nn.Linear(n_in, n_out)
        self.gate = nn.Linear(n_in, n_out)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.lin(x)) * torch.sigmoid(self.gate(x))


def encode_sentence(gru: nn.GRU, words: torch.Tensor, word_mask: torch.Tensor) -> torch.Tensor:
    """words (B, L, d), word_mask (B, L) bool -> s (B, S): the GRU state after the last
    real word (an empty sentence gives the initial zero state)."""
    lengths = word_mask.sum(dim=1)  # (B,)
    out, _ = gru(words)  # (B, L, S)
    idx = (lengths - 1).clamp(min=0)
    s = out[torch.arange(words.shape[0]), idx]  # (B, S)
    return torch.where((lengths > 0).unsqueeze(-1), s, torch.zeros_like(s))


class SemanticModule(nn.Module):
    """What the controller reads a task embedding from: forward(words, word_mask, features,
    candidate_mask) -> (e (B, out_dim), attention (B, C), logits (B, C)). A subclass owns
    `sentence_gru` (s = GRU(V)) and `embed` (what it makes of s and the candidates)."""

    out_dim: int
    sentence_gru: nn.GRU

    def sentence(self, words: torch.Tensor, word_mask: torch.Tensor) -> torch.Tensor:
        """words (B, L, d), word_mask (B, L) bool -> s (B, S) (see encode_sentence)."""
        return encode_sentence(self.sentence_gru, words, word_mask)

    def forward(
        self,
        words: torch.Tensor,
        word_mask: torch.Tensor,
        features: torch.Tensor,
        candidate_mask: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Returns the task embedding e (B, E), attention a (B, C) and logits (B, C).

        features: (B, C, F) candidates f_i; candidate_mask: (B, C) bool, False = padding.
        """
        return self.embed(self.sentence(words, word_mask), features, candidate_mask)

    def embed(
        self, s: torch.Tensor, features: torch.Tensor, candidate_mask: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """s (B, S), features (B, C, F), candidate_mask (B, C) -> e, a, logits."""
        raise NotImplementedError


class SemanticModel(SemanticModule):
    """s = GRU(V); a_i = w_a^T f_a([f_i, s]); a = softmax(a); e' = sum_i a_i f_i;
    e = ReLU(W [e', s] + b)."""

    def __init__(
        self,
        word_dim: int,
        feature_dim: int = 5,
        sentence_dim: int = 32,
        attention_dim: int = 64,
        task_dim: int = 32,
        raw_task: bool = False,
    ) -> None:
        super().__init__()
        self.raw_task = raw_task
        self.sentence_gru = nn.GRU(word_dim, sentence_dim, batch_first=True)
        self.f_a = GatedTanh(feature_dim + sentence_dim, attention_dim)
        self.w_a = nn.Linear(attention_dim, 1, bias=False)
        self.task = nn.Linear(feature_dim + sentence_dim, task_dim)
        self.out_dim = feature_dim + sentence_dim if raw_task else task_dim

    @classmethod
    def of(cls, config: PolicyConfig, word_dim: int) -> SemanticModel:
        """The semantic model of `config`'s sizes over word vectors of `word_dim`."""
        return cls(
            word_dim,
            config.feature_dim,
            config.sentence_dim,
            config.attention_dim,
            config.task_dim,
            config.raw_task,
        )

    def embed(
        self, s: torch.Tensor, features: torch.Tensor, candidate_mask: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        a, logits = self.attend(features, candidate_mask, s)
        return self.task_embedding(features, a, s), a, logits

    def attend(
        self, features: torch.Tensor, candidate_mask: torch.Tensor, s: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """a_i = softmax_i(w_a^T f_a([f_i, s])): features (B, C, F), candidate_mask (B, C),
        s (B, S) -> attention a (B, C) and logits (B, C)."""
        s_rep = s.unsqueeze(1).expand(-1, features.shape[1], -1)  # (B, C, S)
        logits = self.w_a(self.f_a(torch.cat([features, s_rep], dim=-1))).squeeze(-1)  # (B, C)
        logits = logits.masked_fill(~candidate_mask, float("-inf"))
        a = torch.softmax(logits, dim=-1)  # (B, C); padded slots get exactly 0
        a = torch.nan_to_num(a, nan=0.0)  # a row with no candidate at all
        return a, logits

    def task_embedding(
        self, features: torch.Tensor, a: torch.Tensor, s: torch.Tensor
    ) -> torch.Tensor:
        """e = ReLU(W [e', s] + b) with e' = sum_i a_i f_i: features (B, C, F), a (B, C),
        s (B, S) -> (B, E)."""
        e_prime = torch.einsum("bc,bcf->bf", a, features)  # (B, F)
        x = torch.cat([e_prime, s], dim=-1)  # (B, F + S)
        return x if self.raw_task else torch.relu(self.task(x))

"""FF-attention ablation (Table 2 row 4): an MLP over all candidates and s replaces attention."""

from __future__ import annotations

import torch
from torch import nn

from langpolicy.policy.attention import SemanticModule
from langpolicy.policy.config import PolicyConfig
from langpolicy.policy.controller import mlp
from langpolicy.policy.language import WordTable
from langpolicy.policy.model import LanguagePolicy
from langpolicy.policy.variants.flat import MAX_CANDIDATES, flatten_candidates


class FeedForwardSemantic(SemanticModule):
    """s = GRU(V); e = ReLU(MLP([flatten(F), s])): 3 dense layers of mlp_width -> task_dim.
    Returns the SemanticModel's triple with a uniform attention and zero logits."""

    def __init__(self, word_dim: int, config: PolicyConfig) -> None:
        super().__init__()
        self.sentence_gru = nn.GRU(word_dim, config.sentence_dim, batch_first=True)
        n_in = MAX_CANDIDATES * config.feature_dim + config.sentence_dim
        self.f_e = mlp(n_in, config.mlp_width, config.task_dim)
        self.out_dim = config.task_dim

    def embed(
        self, s: torch.Tensor, features: torch.Tensor, candidate_mask: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """s (B, S); features (B, C, F), (B, C) -> e (B, E), a, logits (B, C)."""
        flat = flatten_candidates(features, candidate_mask)  # (B, MAX * F)
        e = torch.relu(self.f_e(torch.cat([flat, s], dim=-1)))
        m = candidate_mask.to(e.dtype)
        a = m / m.sum(-1, keepdim=True).clamp(min=1.0)  # uniform over the real candidates
        return e, a, torch.zeros_like(a)


class FFAttentionPolicy(LanguagePolicy):
    """The paper: "replaced the attention mechanism with a simple feed forward network. This
    network took all image features F as input and generated an intermediate representation
    via a combination with the sentence embedding s (without any attention mechanism). All
    other elements of the approach remained untouched."

    Ours with FeedForwardSemantic for the semantic model: the controller, motor primitive,
    losses (bar L_a, which has no attention to supervise) and inference are ours.
    """

    has_attention = False
    semantic_runtime = False  # no attention to commit, no s of the paper's to snap

    def build_semantic(self, config: PolicyConfig, words: WordTable) -> SemanticModule:
        return FeedForwardSemantic(words.dim, config)

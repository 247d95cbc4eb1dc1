"""PayAttention! baseline (Table 1): the sentence parsed into a fixed alphabet, then attention."""

from __future__ import annotations

import torch
from torch import nn

from langpolicy.policy.attention import GatedTanh
from langpolicy.policy.config import PolicyConfig
from langpolicy.policy.language import WordTable
from langpolicy.policy.losses import LossWeights
from langpolicy.policy.variants.alphabet import SYMBOLS, symbol_table
from langpolicy.policy.variants.step_policy import Condition, RecurrentStepPolicy, TaskInputs


class PayAttentionPolicy(RecurrentStepPolicy):
    """PayAttention! (Abolghasemi et al., CVPR 2019) as the paper describes it: "used a
    fixed alphabet and required information about the task to be extracted from the
    sentence before use in the model".

    Here: a keyword parser (variants.alphabet) maps the sentence onto 15 symbols (action,
    object type, colour, size, shape, quantity) from the training synonyms; z (15,) then
    drives a task-focused attention over the candidates, a_i = softmax(w^T f_a([f_i, z])),
    e' = sum_i a_i f_i, c = ReLU(W [e', z]); LSTMs of 32/16/8 units read [r_t, c] and give
    r_{t+1} and a phase for the stop rule. Word vectors are not read (the table is frozen).

    Where it differs from the original (as we understand it from its abstract and the
    paper's account; the original paper and code were not available to check):

    * no images: the original attends over a convolutional feature map of the camera image
      (task-focused visual attention); ours over the shared candidate features F, so both
      baselines and ours see the same perception;
    * the alphabet: the original's task text named an action and an object (with its
      colour); ours also has size, shape and quantity symbols, which this benchmark's
      sentences need to single out a bowl and say how much to pour. Held-out synonyms and
      words outside the training synonyms are not in the alphabet and are ignored;
    * the attention is trained with ours' guided attention loss L_a (the object label the
      benchmark gives every variant); the original's auxiliary image losses (its VAE-GAN
      reconstruction) have no counterpart here;
    * the motor network predicts r_{t+1} by MSE, not a mixture density over commands, and
      the phase head is our addition for the runner's stop rule.
    """

    def __init__(
        self, config: PolicyConfig, words: WordTable, loss: LossWeights | None = None
    ) -> None:
        super().__init__(config, words, loss, cond_dim=config.task_dim)
        n_sym, n_f = len(SYMBOLS), config.feature_dim
        self.f_a = GatedTanh(n_f + n_sym, config.attention_dim)
        self.w_a = nn.Linear(config.attention_dim, 1, bias=False)
        self.task = nn.Linear(n_f + n_sym, config.task_dim)
        words.embedding.weight.requires_grad_(False)  # the parser reads words, not vectors
        self._table: torch.Tensor | None = None

    def symbols(self, word_ids: torch.Tensor, word_mask: torch.Tensor) -> torch.Tensor:
        """ids (B, L), mask (B, L) -> z (B, S): the symbols of the sentence's known words."""
        if self._table is None or self._table.shape[0] != len(self.words.vocab) + 1:
            self._table = symbol_table(self.words.vocab)  # rebuilt when the vocabulary grows
        z = self._table[word_ids] * word_mask.unsqueeze(-1).to(torch.float32)  # (B, L, S)
        return z.amax(dim=1)

    def sentence_ids(self, sentence: str) -> tuple[torch.Tensor, torch.Tensor]:
        # The parser reads the sentence itself: no MiniLM look-up for new words.
        return self.words.ids([sentence], extend=False, warn=True)

    def condition(self, x: TaskInputs) -> Condition:
        features, candidate_mask = x.features, x.candidate_mask
        z = self.symbols(x.word_ids, x.word_mask)  # (B, S)
        z_rep = z.unsqueeze(1).expand(-1, features.shape[1], -1)  # (B, C, S)
        logits = self.w_a(self.f_a(torch.cat([features, z_rep], dim=-1))).squeeze(-1)
        logits = logits.masked_fill(~candidate_mask, float("-inf"))  # (B, C)
        a = torch.nan_to_num(torch.softmax(logits, dim=-1), nan=0.0)
        e_prime = torch.einsum("bc,bcf->bf", a, features)  # (B, F)
        return torch.relu(self.task(torch.cat([e_prime, z], dim=-1))), a, logits

"""Full RNN baseline (Table 1): a 3-layer LSTM on all candidates F and the sentence s."""

from __future__ import annotations

import torch
from torch import nn

from langpolicy.policy.attention import encode_sentence
from langpolicy.policy.config import PolicyConfig
from langpolicy.policy.language import WordTable
from langpolicy.policy.losses import LossWeights
from langpolicy.policy.variants.flat import MAX_CANDIDATES, flatten_candidates
from langpolicy.policy.variants.step_policy import Condition, RecurrentStepPolicy, TaskInputs


class FullRNNPolicy(RecurrentStepPolicy):
    """As the paper describes its first baseline: "a three-layered LSTM network augmented
    with extracted features F of all objects ... and sentence embedding s. The LSTM network
    concatenated the features in an intermediate embedding and, in turn, predicted the next
    robot configuration."

    Here: s = GRU(V) (sentence_dim, as ours); c = ReLU(W [flatten(F), s]) (task_dim) is the
    intermediate embedding; LSTMs of 32/16/8 units read [r_t, c] and a linear layer gives
    r_{t+1}, trained by MSE on the next step. No attention (the returned attention is
    uniform) and no look-ahead. The phase, which the runner's stop rule needs, is our
    addition: a sigmoid head on the last LSTM trained on t / (T - 1) (the paper does not
    say how its baseline ended a sub-task).
    """

    has_attention = False

    def __init__(
        self, config: PolicyConfig, words: WordTable, loss: LossWeights | None = None
    ) -> None:
        super().__init__(config, words, loss, cond_dim=config.task_dim)
        self.sentence_gru = nn.GRU(words.dim, config.sentence_dim, batch_first=True)
        self.embed = nn.Linear(
            MAX_CANDIDATES * config.feature_dim + config.sentence_dim, config.task_dim
        )

    def condition(self, x: TaskInputs) -> Condition:
        s = encode_sentence(self.sentence_gru, self.words(x.word_ids), x.word_mask)  # (B, S)
        flat = flatten_candidates(x.features, x.candidate_mask)  # (B, MAX * F)
        return torch.relu(self.embed(torch.cat([flat, s], dim=-1))), None, None

"""RNN-controller ablation (Table 2 row 5): ours' attention, a 3-layer LSTM as controller."""

from __future__ import annotations

from langpolicy.policy.attention import SemanticModel
from langpolicy.policy.config import PolicyConfig
from langpolicy.policy.language import WordTable
from langpolicy.policy.losses import LossWeights
from langpolicy.policy.variants.step_policy import Condition, RecurrentStepPolicy, TaskInputs


class RNNControllerPolicy(RecurrentStepPolicy):
    """The paper: "used attention but replaced the controller module with a three-layer
    recurrent neural network that directly predicted the next joint configuration".

    The semantic model (s, attention, e) is ours, trained with L_a; the control GRU, f_w,
    f_phi, f_delta and the motor primitive give way to LSTMs of 32/16/8 units (the Full RNN
    baseline's, as the paper names no sizes) on [r_t, e] -> r_{t+1}, and a phase head for
    the stop rule. Loss: a_t L_next + a_phi L_phi + a_a L_a.
    """

    def __init__(
        self, config: PolicyConfig, words: WordTable, loss: LossWeights | None = None
    ) -> None:
        semantic = SemanticModel.of(config, words.dim)
        super().__init__(config, words, loss, cond_dim=semantic.out_dim)
        self.semantic = semantic

    def condition(self, x: TaskInputs) -> Condition:
        e, attn, logits = self.semantic(
            self.words(x.word_ids), x.word_mask, x.features, x.candidate_mask
        )
        return e, attn, logits

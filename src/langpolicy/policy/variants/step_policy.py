"""RecurrentStepPolicy: a task condition c + a RecurrentStack that predicts r_{t+1} directly."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from langpolicy.constants import N_DOF
from langpolicy.errors import InvalidInputError
from langpolicy.policy import batch as K
from langpolicy.policy.augment import observed_states
from langpolicy.policy.base import (
    ActOutput,
    PolicyModule,
    batch_targets,
    check_candidates,
    check_state,
    smooth_gripper,
    uniform_attention,
)
from langpolicy.policy.config import PolicyConfig
from langpolicy.policy.language import WordTable
from langpolicy.policy.losses import LossWeights, objective
from langpolicy.policy.outputs import ControlOutputs, PolicyOutputs
from langpolicy.policy.variants.recurrent import LSTMState, RecurrentStack

Condition = tuple[torch.Tensor, torch.Tensor | None, torch.Tensor | None]
"""c (B, E); attention a (B, C) and its logits (B, C), or None where there is none."""


class TaskInputs(NamedTuple):
    """A batch of sub-tasks' sentences and candidates, as `condition` reads them."""

    word_ids: torch.Tensor  # (B, L) long
    word_mask: torch.Tensor  # (B, L) bool
    features: torch.Tensor  # (B, C, F) encoded candidates (PolicyModule.encode_features)
    candidate_mask: torch.Tensor  # (B, C) bool


class RecurrentStepPolicy(PolicyModule):
    """Shared by the Full RNN, PayAttention! and RNN-controller variants.

    A subclass passes the width E of its condition and implements `condition` (sentence +
    candidates -> c (B, E)). The stack reads x_t = [r_t, c] and predicts r_{t+1}
    (no motor primitive, no look-ahead) and phi_t. Loss: a_t MSE(r_{t+1}) + a_phi
    MSE(phi_t, t / (T - 1)) (+ a_a L_a where the variant attends), with the config's alphas.
    At run time phi is the phase head's output, unclamped: a sub-task whose phase never
    reaches 0.95 runs to the step limit.
    """

    def __init__(
        self, config: PolicyConfig, words: WordTable, loss: LossWeights | None, cond_dim: int
    ) -> None:
        super().__init__()
        self.own(config, words, loss)
        self.net = RecurrentStack(N_DOF + cond_dim)
        self._c: torch.Tensor | None = None
        self._state: LSTMState | None = None
        self._attention: np.ndarray | None = None

    def condition(self, x: TaskInputs) -> Condition:
        """The task condition of a batch of sub-tasks."""
        raise NotImplementedError

    def task_inputs(self, batch: dict[str, torch.Tensor]) -> TaskInputs:
        """A policy batch's sentences and candidates (the candidates encoded)."""
        feats = self.encode_features(batch[K.FEATURES])
        return TaskInputs(batch[K.WORD_IDS], batch[K.WORD_MASK], feats, batch[K.CANDIDATE_MASK])

    def sentence_ids(self, sentence: str) -> tuple[torch.Tensor, torch.Tensor]:
        """One sentence -> ids (1, L), mask (1, L) (run time: MiniLM learns new words)."""
        return self.words.ids([sentence], extend=True, warn=True)

    def forward(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        """Teacher-forced loss over a batch (see policy.batch for the keys and shapes)."""
        r = self.normalizer(smooth_gripper(batch[K.STATES], self.config.gripper_smoothing))
        c, attn, logits = self.condition(self.task_inputs(batch))
        r_in = observed_states(
            batch, r, self.normalizer, self.config.gripper_smoothing
        )  # perturbed in training; targets come from the clean r (or the commands)
        x = torch.cat([r_in, c.unsqueeze(1).expand(-1, r.shape[1], -1)], dim=-1)  # (B, T, D+E)
        nxt, phi, _ = self.net(x)  # (B, T, D), (B, T)
        out = PolicyOutputs(c, attn, logits, ControlOutputs(nxt, phi))
        return objective(
            out, batch_targets(batch, r, self.normalizer, self.config), self.loss_weights
        )

    @torch.no_grad()
    def reset(
        self, features: np.ndarray, candidate_mask: np.ndarray, sentence: str, state: np.ndarray
    ) -> np.ndarray:
        """Start a sub-task; returns the attention over the candidates (C,) (uniform where
        the variant has none)."""
        f, m = check_candidates(features, candidate_mask)
        check_state(state)
        ids, wmask = self.sentence_ids(sentence)
        feats = self.encode_features(torch.as_tensor(f).unsqueeze(0))
        c, attn, _ = self.condition(TaskInputs(ids, wmask, feats, torch.as_tensor(m).unsqueeze(0)))
        self._c = c
        self._state = None  # the stack starts from zeros, as in training
        self._attention = uniform_attention(m) if attn is None else attn[0].numpy()
        return self._attention.copy()

    @torch.no_grad()
    def act(self, state: np.ndarray, horizon: int = 20) -> ActOutput:
        """One control step in O(1): the LSTM states are carried between calls."""
        if self._c is None or self._attention is None:
            raise InvalidInputError("call reset(...) before act(...)")
        r = self.normalizer(torch.as_tensor(check_state(state)).view(1, 1, N_DOF))
        nxt, phi, self._state = self.net(torch.cat([r, self._c.unsqueeze(1)], -1), self._state)
        target = self.normalizer.inverse(nxt[0, 0]).numpy().astype(np.float64)
        return ActOutput(
            target=target,
            attention=self._attention.copy(),
            phi=float(phi[0, 0]),
            trajectory=target[None].copy(),  # no look-ahead: the next target alone
        )

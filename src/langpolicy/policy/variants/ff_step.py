"""FF-step ablation (Table 2 row 6): ours with an MLP predicting r_{t+1} for the primitive."""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from langpolicy.constants import N_DOF
from langpolicy.errors import InvalidInputError
from langpolicy.policy import batch as K
from langpolicy.policy.attention import SemanticModel
from langpolicy.policy.augment import observed_states, word_vectors
from langpolicy.policy.base import (
    ActOutput,
    PolicyModule,
    attention_accuracy,
    check_state,
    phase_targets,
    smooth_gripper,
    step_targets,
)
from langpolicy.policy.config import PolicyConfig
from langpolicy.policy.controller import DELTA_SCALE, mlp
from langpolicy.policy.gru import gru_sequence
from langpolicy.policy.language import WordTable
from langpolicy.policy.losses import LossWeights, attention_loss, masked_mse, mean_mse
from langpolicy.policy.model import start_subtask
from langpolicy.policy.normalize import Normalizer


class StepController(nn.Module):
    """Ours' controller without the primitive: h_t = GRU(r_t, h_{t-1}), h_{-1} = lift(r_0);
    r_{t+1} = f_step([h_t, e]); phi_t = f_phi([h_t, e]); delta_phi = f_delta(e)."""

    def __init__(self, task_dim: int, hidden: int, mlp_width: int) -> None:
        super().__init__()
        self.gru = nn.GRU(N_DOF, hidden, batch_first=True)
        self.h0 = None if hidden == N_DOF else nn.Linear(N_DOF, hidden)
        self.f_step = mlp(hidden + task_dim, mlp_width, N_DOF)
        self.f_phi = mlp(hidden + task_dim, mlp_width, 1)
        self.f_delta = mlp(task_dim, mlp_width, 1, layers=2)

    def initial_hidden(self, r0: torch.Tensor) -> torch.Tensor:
        """(B, D) normalized start state -> (1, B, H)."""
        h = r0 if self.h0 is None else torch.tanh(self.h0(r0))
        return h.unsqueeze(0)

    def forward(
        self, states: torch.Tensor, e: torch.Tensor, hidden: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """states (B, T, D), e (B, E) -> next (B, T, D), phi (B, T), delta (B,), hidden."""
        h0 = self.initial_hidden(states[:, 0]) if hidden is None else hidden
        if torch.is_grad_enabled():  # training: the hand-written recurrence (policy.gru)
            h = gru_sequence(self.gru, states, h0)  # (B, T, H)
            hidden = h[:, -1].unsqueeze(0)
        else:
            h, hidden = self.gru(states, h0)  # (B, T, H)
        x = torch.cat([h, e.unsqueeze(1).expand(-1, h.shape[1], -1)], dim=-1)
        phi = torch.sigmoid(self.f_phi(x)).squeeze(-1)
        delta = DELTA_SCALE * torch.sigmoid(self.f_delta(e)).squeeze(-1)
        return self.f_step(x), phi, delta, hidden


class FFStepPolicy(PolicyModule):
    """The paper: "maintained the attention model but replaced only the motor primitives with
    a feed forward neural network" (and so "lost the ability to generate entire
    trajectories").

    Ours' semantic model and control GRU, f_phi and f_delta; an MLP f_step (3 layers of
    mlp_width, as f_w) gives r_{t+1} in place of H(phi_t + delta_phi) w_t. Loss: ours' alphas
    on L_a, L_t (the next step only: there is no trajectory to compare), L_phi and L_delta;
    L_w has no weights to smooth. Inference keeps ours' monotone phase (phi_t >=
    phi_{t-1} + 0.5 delta_phi), so the stop rule is the same; the ActOutput trajectory is the
    next target alone.
    """

    semantic_runtime = True

    reads_word_noise = True

    def __init__(
        self, config: PolicyConfig, words: WordTable, loss: LossWeights | None = None
    ) -> None:
        super().__init__()
        self.config = config
        self.words = words
        self.loss_weights = config.loss if loss is None else loss
        self.normalizer = Normalizer(N_DOF)
        self.semantic = SemanticModel(
            words.dim,
            config.feature_dim,
            config.sentence_dim,
            config.attention_dim,
            config.task_dim,
            config.raw_task,
        )
        self.controller = StepController(
            self.semantic.out_dim, config.controller_hidden, config.mlp_width
        )
        self._e: torch.Tensor | None = None
        self._hidden: torch.Tensor | None = None
        self._phi: torch.Tensor | None = None
        self._attention: np.ndarray | None = None

    def forward(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        """Teacher-forced loss over a batch (see policy.batch for the keys and shapes)."""
        words = word_vectors(self.words, batch)  # (B, L, d), noisy in training
        e, attn, logits = self.semantic(
            words,
            batch[K.WORD_MASK],
            self.encode_features(batch[K.FEATURES]),
            batch[K.CANDIDATE_MASK],
        )
        r = self.normalizer(smooth_gripper(batch[K.STATES], self.config.gripper_smoothing))
        mask, length = batch[K.MASK], batch[K.LENGTH]  # (B, T), (B,)
        nxt, phi, delta, _ = self.controller(
            observed_states(batch, r, self.normalizer, self.config.gripper_smoothing), e
        )
        y = step_targets(
            batch, r, self.normalizer, self.config.target, self.config.gripper_smoothing
        )
        l_next = masked_mse(nxt[:, :-1], y[:, 1:], mask[:, 1:])  # ours' targets (config.target)
        l_phi = masked_mse(phi, phase_targets(length, r.shape[1]), mask)
        l_delta = mean_mse(delta, 1.0 / (length.to(r.dtype) - 1).clamp(min=1))
        label = batch[K.ATTENTION_LABEL]
        l_att = attention_loss(logits, label)
        w = self.loss_weights
        loss = w.attention * l_att + w.trajectory * l_next + w.phase * l_phi + w.delta * l_delta
        info = {
            "loss": float(loss.detach()),
            "attention": float(l_att.detach()),
            "trajectory": float(l_next.detach()),
            "next_step": float(l_next.detach()),
            "phase": float(l_phi.detach()),
            "delta": float(l_delta.detach()),
            "attention_accuracy": attention_accuracy(attn, label),
        }
        return loss, info

    @torch.no_grad()
    def reset(
        self,
        features: np.ndarray,
        candidate_mask: np.ndarray,
        sentence: str,
        state: np.ndarray,
        choice: int | None = None,
    ) -> np.ndarray:
        """Start a sub-task; returns the attention over the candidates (C,). `choice`: as
        LanguagePolicy.reset."""
        self._e, self._hidden, self._attention = start_subtask(
            self, features, candidate_mask, sentence, state, choice
        )
        self._phi = None
        return self._attention.copy()

    @torch.no_grad()
    def act(self, state: np.ndarray, horizon: int = 20) -> ActOutput:
        """One control step in O(1): the GRU state is carried between calls."""
        if self._e is None or self._hidden is None or self._attention is None:
            raise InvalidInputError("call reset(...) before act(...)")
        r = self.normalizer(torch.as_tensor(check_state(state)).view(1, 1, N_DOF))
        nxt, phi, delta, self._hidden = self.controller(r, self._e, self._hidden)
        phi = phi[:, 0]
        phi = self.bounded_phase(phi, self._phi, delta)  # ours' monotone phase (same stop rule)
        self._phi = phi
        target = self.normalizer.inverse(nxt[0, 0]).numpy().astype(np.float64)
        return ActOutput(
            target=target,
            attention=self._attention.copy(),
            phi=float(phi[0]),
            trajectory=target[None].copy(),
        )

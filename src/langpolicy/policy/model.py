"""The model: a semantic model gives the task embedding e, a recurrent controller reads it.

`TaskPolicy` is what ours (`LanguagePolicy`) and the FF-step ablation share: the
teacher-forced pass (`outputs`, typed: policy.outputs), the objective over it
(policy.losses) and the run time (policy.runtime). A subclass names its controller.
"""

from __future__ import annotations

import numpy as np
import torch

from langpolicy.constants import N_DOF
from langpolicy.policy import batch as K
from langpolicy.policy.attention import SemanticModel, SemanticModule
from langpolicy.policy.augment import observed_states, word_vectors
from langpolicy.policy.base import (
    ActOutput,
    PolicyModule,
    batch_targets,
    check_state,
    smooth_gripper,
)
from langpolicy.policy.config import CLASS_ENCODINGS, N_CLASSES, PolicyConfig
from langpolicy.policy.controller import Controller, RecurrentController
from langpolicy.policy.language import WordTable
from langpolicy.policy.losses import LossWeights, Targets, objective
from langpolicy.policy.outputs import Decode, PolicyOutputs
from langpolicy.policy.runtime import (
    RecurrentRuntime,
    Subtask,
    bounds_of,
    committed,
    start_subtask,
)

__all__ = [
    "CLASS_ENCODINGS",
    "MODEL_VERSION",
    "N_CLASSES",
    "ActOutput",
    "LanguagePolicy",
    "PolicyConfig",
    "TaskPolicy",
    "committed",
    "smooth_gripper",
    "start_subtask",
]

MODEL_VERSION = 1


class TaskPolicy(PolicyModule):
    """Words + candidates -> e (`build_semantic`); states + e -> the controller's plan
    (`build_controller`); trained on policy.losses.objective, run by policy.runtime.

    `loss` (a variant's preset, langpolicy.policy.variants) replaces config.loss.
    """

    semantic_runtime = True
    reads_word_noise = True
    samples_loss_steps = True
    """Whether forward() honours a batch's LOSS_STEPS (the heads at sampled steps)."""

    def __init__(
        self, config: PolicyConfig, words: WordTable, loss: LossWeights | None = None
    ) -> None:
        super().__init__()
        self.own(config, words, loss)
        self.semantic = self.build_semantic(config, words)
        self.controller = self.build_controller(config)
        self.monotone_phase = True
        """Bound the phase at run time (policy.phase.PhaseBounds)."""
        self.runtime = RecurrentRuntime()

    def build_semantic(self, config: PolicyConfig, words: WordTable) -> SemanticModule:
        """(words, word_mask, features, candidate_mask) -> (e (B, E), a (B, C), logits (B, C));
        the module has `out_dim` = E."""
        return SemanticModel.of(config, words.dim)

    def build_controller(self, config: PolicyConfig) -> RecurrentController:
        raise NotImplementedError

    @property
    def decode(self) -> Decode | None:
        """The plan -> targets at given phases (the motor primitive); None: the plan is the
        next target."""
        return None

    # --- training ------------------------------------------------------------------
    def outputs(self, batch: dict[str, torch.Tensor]) -> tuple[PolicyOutputs, Targets]:
        """The teacher-forced pass over a batch (see policy.batch for the keys and shapes)
        and what it should have output."""
        cfg = self.config
        words = word_vectors(self.words, batch)  # (B, L, d), noisy in training
        e, attn, logits = self.semantic(
            words,
            batch[K.WORD_MASK],
            self.encode_features(batch[K.FEATURES]),
            batch[K.CANDIDATE_MASK],
        )
        r = self.normalizer(smooth_gripper(batch[K.STATES], cfg.gripper_smoothing))  # (B,T,D)
        # what the GRU sees: perturbed in training; targets come from the clean r (commands)
        r_in = observed_states(batch, r, self.normalizer, cfg.gripper_smoothing)
        steps = None
        if K.LOSS_STEPS in batch and self.samples_loss_steps:
            a = batch[K.LOSS_STEPS]  # (B, K): the sampled steps, then their successors
            steps = torch.cat([a, (a + 1).clamp(max=r.shape[1] - 1)], dim=1)  # (B, 2K)
        attended = self.has_attention  # else: no attention to supervise (FF-attention)
        out = PolicyOutputs(
            e,
            attn if attended else None,
            logits if attended else None,
            self.controller(r_in, e, at=steps),
            steps,
        )
        return out, batch_targets(batch, r, self.normalizer, cfg)

    def forward(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        """Teacher-forced loss over a batch and its terms (policy.losses.objective)."""
        out, targets = self.outputs(batch)
        points = self.config.trajectory_points
        return objective(out, targets, self.loss_weights, self.decode, points)

    # --- inference -----------------------------------------------------------------
    @torch.no_grad()
    def reset(
        self,
        features: np.ndarray,
        candidate_mask: np.ndarray,
        sentence: str,
        state: np.ndarray,
        choice: int | None = None,
    ) -> np.ndarray:
        """Start a sub-task: candidates (C, 5) + mask (C,), the sentence, the start state (7,).
        Returns the attention over the candidates (C,). `choice`: the candidate that
        `config.commit_attention` commits to (default: the most attended one)."""
        e, hidden, attention = start_subtask(
            self, features, candidate_mask, sentence, state, choice
        )
        bounds = bounds_of([(self.config, self.monotone_phase)])
        delta = self.controller.delta_phi(e)
        self.runtime.start(Subtask(e, hidden, delta, attention, bounds))
        return attention.copy()

    @torch.no_grad()
    def act(self, state: np.ndarray, horizon: int = 20) -> ActOutput:
        """One control step in O(1): the recurrent state is carried between calls."""
        sub = self.runtime.current()
        dev = self.normalizer.low.device
        r = self.normalizer(torch.as_tensor(check_state(state), device=dev).unsqueeze(0))  # (1,D)
        step = self.runtime.step(r, self.controller.cell, self.decode, horizon)
        return ActOutput(
            target=self.normalizer.inverse(step.target)[0].cpu().numpy().astype(np.float64),
            attention=sub.attention.copy(),
            phi=float(step.phi[0]),
            trajectory=self.normalizer.inverse(step.trajectory)[0].cpu().numpy().astype(np.float64),
        )


class LanguagePolicy(TaskPolicy):
    """The paper's model: words + candidates -> e; states -> motor primitive -> r_{t+1}.

    Subclasses may swap the semantic model through `build_semantic` (the FF-attention
    ablation).
    """

    controller: Controller

    def build_controller(self, config: PolicyConfig) -> Controller:
        return Controller(
            N_DOF,
            self.semantic.out_dim,
            config.controller_hidden,
            config.mlp_width,
            config.n_basis,
            # without an L_delta term (a loss ablation) delta_phi can only learn through L_t
            config.detach_delta and self.loss_weights.delta > 0,
        )

    @property
    def decode(self) -> Decode:
        return self.controller.primitive

"""LanguagePolicy: semantic model + control model; forward(batch) -> (loss, info); act."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from langpolicy.constants import N_DOF
from langpolicy.errors import InvalidInputError
from langpolicy.policy import batch as K
from langpolicy.policy.attention import SemanticModel, SemanticModule
from langpolicy.policy.augment import observed_states, word_vectors
from langpolicy.policy.base import (
    ActOutput,
    PolicyModule,
    check_candidates,
    check_state,
    smooth_gripper,
    step_targets,
)
from langpolicy.policy.config import CLASS_ENCODINGS, N_CLASSES, PolicyConfig
from langpolicy.policy.controller import Controller
from langpolicy.policy.language import WordTable
from langpolicy.policy.losses import LossWeights, attention_loss, masked_mse, mean_mse
from langpolicy.policy.normalize import Normalizer

__all__ = [
    "CLASS_ENCODINGS",
    "MODEL_VERSION",
    "N_CLASSES",
    "ActOutput",
    "LanguagePolicy",
    "PolicyConfig",
    "smooth_gripper",
]

MODEL_VERSION = 1


class LanguagePolicy(PolicyModule):
    """The paper's model: words + candidates -> e; states -> motor primitive -> r_{t+1}.

    `loss` (a variant's preset, langpolicy.policy.variants) replaces config.loss; subclasses
    may swap the semantic model through `build_semantic` (the FF-attention ablation).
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
        self.semantic = self.build_semantic(config, words)
        self.controller = Controller(
            N_DOF,
            self.semantic.out_dim,
            config.controller_hidden,
            config.mlp_width,
            config.n_basis,
            # without an L_delta term (a loss ablation) delta_phi can only learn through L_t
            config.detach_delta and self.loss_weights.delta > 0,
        )
        self._e: torch.Tensor | None = None
        self._hidden: torch.Tensor | None = None
        self._phi: torch.Tensor | None = None
        self.monotone_phase = True
        self._attention: np.ndarray | None = None

    def build_semantic(self, config: PolicyConfig, words: WordTable) -> SemanticModule:
        """(words, word_mask, features, candidate_mask) -> (e (B, E), a (B, C), logits (B, C));
        the module has `out_dim` = E."""
        return SemanticModel(
            words.dim,
            config.feature_dim,
            config.sentence_dim,
            config.attention_dim,
            config.task_dim,
            config.raw_task,
        )

    # --- training ------------------------------------------------------------------
    def forward(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        """Teacher-forced loss over a batch (see policy.batch for the keys and shapes)."""
        cfg = self.config
        words = word_vectors(self.words, batch)  # (B, L, d), noisy in training
        e, attn, logits = self.semantic(
            words,
            batch[K.WORD_MASK],
            self.encode_features(batch[K.FEATURES]),
            batch[K.CANDIDATE_MASK],
        )
        r = self.normalizer(smooth_gripper(batch[K.STATES], cfg.gripper_smoothing))  # (B,T,D)
        # the trajectory the primitives fit, indexed like r: y_t sits at phi_t
        y = step_targets(batch, r, self.normalizer, cfg.target, cfg.gripper_smoothing)
        mask = batch[K.MASK]  # (B, T)
        length = batch[K.LENGTH].to(r.dtype)  # (B,)
        r_in = observed_states(
            batch, r, self.normalizer, cfg.gripper_smoothing
        )  # what the GRU sees (perturbed in training)
        t = torch.arange(r.shape[1], device=r.device, dtype=r.dtype)
        phi_star = (t.unsqueeze(0) / (length - 1).clamp(min=1).unsqueeze(1)).clamp(max=1.0)
        if K.LOSS_STEPS in batch:
            l_next, l_traj, l_phi, l_w, delta = self._sampled_step_losses(
                batch, r_in, e, y, phi_star
            )
        else:
            nxt, w, phi, delta = self.controller(r_in, e)
            step_mask = mask[:, 1:]  # a next target exists
            l_next = masked_mse(nxt[:, :-1], y[:, 1:], step_mask)
            l_traj = l_next
            if cfg.trajectory_points > 0:
                l_traj = l_next + self._whole_trajectory_loss(y, w, mask, batch[K.LENGTH])
            l_phi = masked_mse(phi, phi_star, mask)  # (B, T)
            l_w = masked_mse(w[:, 1:], w[:, :-1], step_mask)
        l_delta = mean_mse(delta, 1.0 / (length - 1).clamp(min=1))
        if self.has_attention:
            l_att = attention_loss(logits, batch[K.ATTENTION_LABEL])
        else:  # no attention to supervise (the FF-attention ablation)
            l_att = r.new_zeros(())
        wts = self.loss_weights
        loss = (
            wts.attention * l_att
            + wts.trajectory * l_traj
            + wts.phase * l_phi
            + wts.weights * l_w
            + wts.delta * l_delta
        )
        label = batch[K.ATTENTION_LABEL]
        valid = label >= 0
        acc = (attn.argmax(-1) == label)[valid].float().mean() if bool(valid.any()) else attn[:0]
        info = {
            "loss": float(loss.detach()),
            "attention": float(l_att.detach()),
            "trajectory": float(l_traj.detach()),
            "next_step": float(l_next.detach()),
            "phase": float(l_phi.detach()),
            "weights": float(l_w.detach()),
            "delta": float(l_delta.detach()),
            "attention_accuracy": (
                float(acc.detach()) if acc.numel() and self.has_attention else float("nan")
            ),
        }
        return loss, info

    def _sampled_step_losses(
        self,
        batch: dict[str, torch.Tensor],
        r_in: torch.Tensor,
        e: torch.Tensor,
        y: torch.Tensor,
        phi_star: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """L_next, L_t, L_phi, L_w at K sampled steps a per sequence (batch LOSS_STEPS) and
        their successors a + 1, instead of at every step: the GRU still reads the whole
        sequence, the heads (most of a step's arithmetic) run at 2K steps. Each sequence's
        K terms carry weight (T_b - 1) / K, so every loss estimates its all-steps masked
        mean, in which a sequence counts by its length. (l_next, l_traj, l_phi, l_w, delta)."""
        a = batch[K.LOSS_STEPS]  # (B, K)
        k, steps = a.shape[1], r_in.shape[1]
        sel = torch.cat([a, (a + 1).clamp(max=steps - 1)], dim=1)  # (B, 2K)
        nxt, w, phi, delta = self.controller(r_in, e, at=sel)  # (B, 2K, ...)
        length = batch[K.LENGTH].to(r_in.dtype)
        share = ((length - 1).clamp(min=0) / k).unsqueeze(1).expand(-1, k)  # (B, K)
        y_next = torch.gather(y, 1, sel[:, k:].unsqueeze(-1).expand(-1, -1, y.shape[-1]))
        l_next = masked_mse(nxt[:, :k], y_next, share)
        l_traj = l_next
        if self.config.trajectory_points > 0:
            l_traj = l_next + self._whole_trajectory_loss(y, w[:, :k], share, batch[K.LENGTH])
        l_phi = masked_mse(phi, torch.gather(phi_star, 1, sel), torch.cat([share, share], 1))
        l_w = masked_mse(w[:, k:], w[:, :k], share)
        return l_next, l_traj, l_phi, l_w, delta

    def _whole_trajectory_loss(
        self, r: torch.Tensor, w: torch.Tensor, mask: torch.Tensor, length: torch.Tensor
    ) -> torch.Tensor:
        p = self.config.trajectory_points
        grid = torch.linspace(0.0, 1.0, p, device=r.device)  # (P,)
        idx = (grid.unsqueeze(0) * (length - 1).unsqueeze(1)).round().long()  # (B, P)
        target = torch.gather(r, 1, idx.unsqueeze(-1).expand(-1, -1, r.shape[-1]))  # (B,P,D)
        pred = self.controller.primitive(grid.expand(*w.shape[:2], p), w)  # (B, T, P, D)
        return masked_mse(pred, target.unsqueeze(1).expand_as(pred), mask)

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
        self._e, self._hidden, self._attention = start_subtask(
            self, features, candidate_mask, sentence, state, choice
        )
        self._phi = None
        return self._attention.copy()

    @torch.no_grad()
    def act(self, state: np.ndarray, horizon: int = 20) -> ActOutput:
        """One control step in O(1): the recurrent state is carried between calls."""
        if self._e is None or self._hidden is None or self._attention is None:
            raise InvalidInputError("call reset(...) before act(...)")
        dev = self.normalizer.low.device
        r = self.normalizer(torch.as_tensor(check_state(state), device=dev).unsqueeze(0))  # (1,D)
        nxt, w, phi, delta, self._hidden = self.controller.step(r, self._hidden, self._e)
        if self.monotone_phase:
            # Deviation (inference only): the phase never stalls. Where the demonstrations
            # hold still (the pour), the state alone cannot tell the phase, and the
            # predicted phi can settle on a fixed point; phi_t >= phi_{t-1} + k delta_phi
            # (and, with a phase ceiling, does not jump either).
            phi = self.bounded_phase(phi, self._phi, delta)
            nxt = self.controller.primitive((phi + delta).unsqueeze(-1), w).squeeze(-2)
            self._phi = phi
        phases = torch.linspace(float(phi[0]), 1.0, horizon, device=dev).unsqueeze(0)  # (1, P)
        traj = self.controller.primitive(phases, w)  # (1, P, D)
        return ActOutput(
            target=self.normalizer.inverse(nxt)[0].cpu().numpy().astype(np.float64),
            attention=self._attention.copy(),
            phi=float(phi[0]),
            trajectory=self.normalizer.inverse(traj)[0].cpu().numpy().astype(np.float64),
        )


def start_subtask(
    policy: Any,
    features: np.ndarray,
    candidate_mask: np.ndarray,
    sentence: str,
    state: np.ndarray,
    choice: int | None = None,
) -> tuple[torch.Tensor, torch.Tensor, np.ndarray]:
    """The semantic model's task embedding e, the controller's first hidden state (from the
    start state r_0) and the attention (C,), for a policy with ours' semantic model and an
    `initial_hidden` controller (ours, and the FF-step ablation). `choice` (with
    `config.commit_attention`): the candidate e' reads instead of the most attended one."""
    f, m = check_candidates(features, candidate_mask)
    dev = policy.normalizer.low.device  # the policy's device (--device)
    ids, wmask = (t.to(dev) for t in policy.words.ids([sentence], extend=True, warn=True))
    words = policy.words(ids)  # (1, L, d)
    feats = policy.encode_features(torch.as_tensor(f, device=dev).unsqueeze(0))  # (1, C, F)
    cmask = torch.as_tensor(m, device=dev).unsqueeze(0)  # (1, C)
    sem = policy.semantic
    cfg = policy.config
    if cfg.semantic_settings:  # deviations at run time: see PolicyConfig
        if not isinstance(sem, SemanticModel):
            raise InvalidInputError(
                f"{' and '.join(cfg.semantic_settings)} need the paper's semantic model; "
                f"variant {cfg.variant!r} has {type(sem).__name__}"
            )
        s = sem.sentence(words, wmask)  # (1, S): the attention reads the sentence's own
        attn, _ = sem.attend(feats, cmask, s)  # (1, C)
        s_e = policy.bank.snap(policy, sentence, s) if cfg.snap_sentence else s
        a_e = committed(attn, cmask, choice) if cfg.commit_attention else attn  # (1, C)
        e = sem.task_embedding(feats, a_e, s_e)
    else:
        e, attn, _ = sem(words, wmask, feats, cmask)
    r0 = policy.normalizer(torch.as_tensor(check_state(state), device=dev).unsqueeze(0))
    return e, policy.controller.initial_hidden(r0), attn[0].cpu().numpy()


def committed(attn: torch.Tensor, cmask: torch.Tensor, choice: int | None = None) -> torch.Tensor:
    """One-hot (1, C) at `choice`, or at the most attended candidate; no candidate at all
    keeps the (all-zero) attention."""
    if not bool(cmask.any()):
        return attn
    idx = int(attn[0].argmax()) if choice is None else choice
    if not 0 <= idx < cmask.shape[1] or not bool(cmask[0, idx]):
        raise InvalidInputError(
            f"choice {idx} is not a candidate; candidates are slots "
            f"{torch.nonzero(cmask[0]).flatten().tolist()}"
        )
    return F.one_hot(torch.tensor([idx]), cmask.shape[1]).to(attn)

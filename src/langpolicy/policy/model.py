"""LanguagePolicy: semantic model + control model; forward(batch) -> (loss, info); act."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from langpolicy.constants import N_DOF
from langpolicy.errors import InvalidInputError
from langpolicy.policy import batch as K
from langpolicy.policy.attention import SemanticModel
from langpolicy.policy.controller import Controller
from langpolicy.policy.language import WordTable
from langpolicy.policy.losses import LossWeights, attention_loss, masked_mse
from langpolicy.policy.normalize import Normalizer

MODEL_VERSION = 1
CLASS_ENCODINGS = ("index", "onehot")
N_CLASSES = 23


@dataclass(frozen=True)
class PolicyConfig:
    """Model shape; defaults are the paper's sizes."""

    encoder: str = "minilm"
    sentence_dim: int = 32
    attention_dim: int = 64
    task_dim: int = 32
    raw_task: bool = False
    """Feed the controller [e', s] as the released code did, instead of e = ReLU(W[e', s])."""
    class_encoding: str = "index"
    """"index": f = [class / 22, box] as the paper; "onehot": [one-hot class (23), box]
    (a deviation: the attention no longer has to untangle colour, size and shape from one
    number)."""
    controller_hidden: int = 7
    mlp_width: int = 77
    n_basis: int = 11
    trajectory_points: int = 16
    """L_t also compares H(phi_j) w_t at this many phases over [0, 1] with the demonstration
    (the paper's whole-trajectory loss); 0 keeps only the next-step term."""
    gripper_smoothing: int = 9
    """Window (steps) of the moving average that smooths the binary gripper target."""
    loss: LossWeights = field(default_factory=LossWeights)

    def __post_init__(self) -> None:
        for name in (
            "sentence_dim",
            "attention_dim",
            "task_dim",
            "controller_hidden",
            "mlp_width",
            "n_basis",
        ):
            if getattr(self, name) < 1:
                raise InvalidInputError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.trajectory_points < 0:
            raise InvalidInputError(f"trajectory_points must be >= 0, got {self.trajectory_points}")
        if self.class_encoding not in CLASS_ENCODINGS:
            raise InvalidInputError(
                f"class_encoding must be one of {CLASS_ENCODINGS}, got {self.class_encoding!r}"
            )
        if self.gripper_smoothing < 1 or self.gripper_smoothing % 2 == 0:
            raise InvalidInputError(
                f"gripper_smoothing must be an odd number >= 1, got {self.gripper_smoothing}"
            )

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PolicyConfig:
        d = dict(d)
        d["loss"] = LossWeights(**d.get("loss", {}))
        return cls(**d)


@dataclass
class ActOutput:
    """What one control step returns (raw units)."""

    target: np.ndarray  # (7,) next joint targets + gripper command
    attention: np.ndarray  # (C,) over the candidates
    phi: float
    trajectory: np.ndarray  # (P, 7) predicted rest of the trajectory, phases phi..1


def smooth_gripper(states: torch.Tensor, window: int) -> torch.Tensor:
    """Moving average of the gripper channel over time: (B, T, D) -> (B, T, D)."""
    if window <= 1:
        return states
    g = states[..., -1:].transpose(1, 2)  # (B, 1, T)
    g = F.pad(g, (window // 2, window // 2), mode="replicate")
    g = F.avg_pool1d(g, window, stride=1).transpose(1, 2)  # (B, T, 1)
    return torch.cat([states[..., :-1], g], dim=-1)


class LanguagePolicy(nn.Module):
    """The paper's model: words + candidates -> e; states -> motor primitive -> r_{t+1}."""

    def __init__(self, config: PolicyConfig, words: WordTable) -> None:
        super().__init__()
        self.config = config
        self.words = words
        self.normalizer = Normalizer(N_DOF)
        feature_dim = 5 if config.class_encoding == "index" else N_CLASSES + 4
        self.semantic = SemanticModel(
            words.dim,
            feature_dim,
            config.sentence_dim,
            config.attention_dim,
            config.task_dim,
            config.raw_task,
        )
        self.controller = Controller(
            N_DOF,
            self.semantic.out_dim,
            config.controller_hidden,
            config.mlp_width,
            config.n_basis,
        )
        self._e: torch.Tensor | None = None
        self._hidden: torch.Tensor | None = None
        self._phi: torch.Tensor | None = None
        self.monotone_phase = True
        self.phase_floor = 0.5
        """Least phase progress per step, as a share of delta_phi (with monotone_phase)."""
        self._attention: np.ndarray | None = None

    # --- training ------------------------------------------------------------------
    def forward(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        """Teacher-forced loss over a batch (see policy.batch for the keys and shapes)."""
        cfg = self.config
        words = self.words(batch[K.WORD_IDS])  # (B, L, d)
        e, attn, logits = self.semantic(
            words,
            batch[K.WORD_MASK],
            self.encode_features(batch[K.FEATURES]),
            batch[K.CANDIDATE_MASK],
        )
        r = self.normalizer(smooth_gripper(batch[K.STATES], cfg.gripper_smoothing))  # (B,T,D)
        mask = batch[K.MASK]  # (B, T)
        length = batch[K.LENGTH].to(r.dtype)  # (B,)
        nxt, w, phi, delta = self.controller(r, e)
        step_mask = mask[:, 1:]  # a next target exists
        l_next = masked_mse(nxt[:, :-1], r[:, 1:], step_mask)
        l_traj = l_next
        if cfg.trajectory_points > 0:
            l_traj = l_next + self._whole_trajectory_loss(r, w, mask, batch[K.LENGTH])
        t = torch.arange(r.shape[1], device=r.device, dtype=r.dtype)
        phi_star = t.unsqueeze(0) / (length - 1).clamp(min=1).unsqueeze(1)  # (B, T)
        l_phi = masked_mse(phi, phi_star.clamp(max=1.0), mask)
        l_w = masked_mse(w[:, 1:], w[:, :-1], step_mask)
        l_delta = F.mse_loss(delta, 1.0 / (length - 1).clamp(min=1))
        l_att = attention_loss(logits, batch[K.ATTENTION_LABEL])
        wts = cfg.loss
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
            "attention_accuracy": float(acc.detach()) if acc.numel() else float("nan"),
        }
        return loss, info

    def encode_features(self, f: torch.Tensor) -> torch.Tensor:
        """Candidates (..., 5) = [class / 22, box] -> what the attention sees."""
        if self.config.class_encoding == "index":
            return f
        idx = (f[..., 0] * (N_CLASSES - 1)).round().long().clamp(0, N_CLASSES - 1)
        onehot = F.one_hot(idx, N_CLASSES).to(f.dtype)
        present = (f.abs().sum(-1, keepdim=True) > 0).to(f.dtype)  # empty slots stay zero
        return torch.cat([onehot * present, f[..., 1:]], dim=-1)  # (..., 27)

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
        self, features: np.ndarray, candidate_mask: np.ndarray, sentence: str, state: np.ndarray
    ) -> np.ndarray:
        """Start a sub-task: candidates (C, 5) + mask (C,), the sentence, the start state (7,).
        Returns the attention over the candidates (C,)."""
        f = np.asarray(features, dtype=np.float32)
        if f.ndim != 2 or f.shape[1] != 5:
            raise InvalidInputError(f"features must have shape (C, 5), got {f.shape}")
        m = np.asarray(candidate_mask, dtype=bool)
        if m.shape != (f.shape[0],):
            raise InvalidInputError(
                f"candidate_mask must have shape ({f.shape[0]},), got {m.shape}"
            )
        ids, wmask = self.words.ids([sentence], extend=True, warn=True)
        words = self.words(ids)
        e, attn, _ = self.semantic(
            words,
            wmask,
            self.encode_features(torch.as_tensor(f).unsqueeze(0)),
            torch.as_tensor(m).unsqueeze(0),
        )
        self._e = e
        r0 = self.normalizer(torch.as_tensor(_state(state)).unsqueeze(0))
        self._hidden = self.controller.initial_hidden(r0)
        self._phi = None
        self._attention = attn[0].numpy()
        return self._attention.copy()

    @torch.no_grad()
    def act(self, state: np.ndarray, horizon: int = 20) -> ActOutput:
        """One control step in O(1): the recurrent state is carried between calls."""
        if self._e is None or self._hidden is None or self._attention is None:
            raise InvalidInputError("call reset(...) before act(...)")
        r = self.normalizer(torch.as_tensor(_state(state)).unsqueeze(0))  # (1, D)
        nxt, w, phi, delta, self._hidden = self.controller.step(r, self._hidden, self._e)
        if self.monotone_phase:
            # Deviation (inference only): the phase never stalls. Where the demonstrations
            # hold still (the pour), the state alone cannot tell the phase, and the
            # predicted phi can settle on a fixed point; phi_t >= phi_{t-1} + k delta_phi.
            if self._phi is not None:
                phi = torch.maximum(phi, self._phi + self.phase_floor * delta)
            nxt = self.controller.primitive((phi + delta).unsqueeze(-1), w).squeeze(-2)
            self._phi = phi
        phases = torch.linspace(float(phi[0]), 1.0, horizon).unsqueeze(0)  # (1, P)
        traj = self.controller.primitive(phases, w)  # (1, P, D)
        return ActOutput(
            target=self.normalizer.inverse(nxt)[0].numpy().astype(np.float64),
            attention=self._attention.copy(),
            phi=float(phi[0]),
            trajectory=self.normalizer.inverse(traj)[0].numpy().astype(np.float64),
        )


def _state(state: np.ndarray) -> np.ndarray:
    s = np.asarray(state, dtype=np.float32)
    if s.shape != (N_DOF,) or not np.isfinite(s).all():
        raise InvalidInputError(f"state must be a finite ({N_DOF},) vector, got {s.shape}")
    return s

"""PolicyModule: the contract every variant keeps with the trainer, checkpoints and runner."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from langpolicy.constants import N_DOF
from langpolicy.errors import InvalidInputError
from langpolicy.policy import batch as K
from langpolicy.policy.batch import COMMANDS
from langpolicy.policy.config import N_CLASSES, PolicyConfig
from langpolicy.policy.language import WordTable
from langpolicy.policy.losses import LossWeights, Targets
from langpolicy.policy.normalize import Normalizer
from langpolicy.policy.phase import phase_targets
from langpolicy.policy.sentence_bank import SentenceBank

INFO_KEYS: tuple[str, ...] = ("loss", "attention_accuracy")
"""What every forward's info dict holds (the trainer logs them; validation keeps the best
`loss`); variants add their own named losses."""


@dataclass
class ActOutput:
    """What one control step returns (raw units)."""

    target: np.ndarray  # (7,) next joint targets + gripper command
    attention: np.ndarray  # (C,) over the candidates (uniform where a variant has none)
    phi: float
    trajectory: np.ndarray  # (P, 7) predicted rest of the trajectory, phases phi..1; a variant
    # without a look-ahead gives its next target alone (P = 1)


class PolicyModule(nn.Module):
    """What the trainer, checkpoints and the runner rely on; variants subclass it.

    * ``forward(batch) -> (loss, info)``: a teacher-forced scalar loss over a policy batch
      (langpolicy.policy.batch) and floats named in INFO_KEYS (plus the variant's own);
    * ``reset(features (C, 5), mask (C,), sentence, state (7,)) -> attention (C,)``;
    * ``act(state (7,)) -> ActOutput``: one O(1) control step; ``phi`` drives the runner's
      stop rule (a sub-task ends at phi >= 0.95). Ours, FF-attention and FF-step keep their
      sub-task state in a policy.runtime.RecurrentRuntime.

    Subclasses set ``config``, ``words`` and ``normalizer`` (its statistics are saved in
    every checkpoint) and ``has_attention`` (False: the attention returned is uniform over
    the candidates and means nothing).
    """

    config: PolicyConfig
    words: WordTable
    normalizer: Normalizer
    has_attention: bool = True
    bank: SentenceBank = SentenceBank(())
    """The distinct training sentences (saved with the policy; `config.snap_sentence` reads
    them). Empty for a policy saved before it existed; `set_sentence_bank` replaces it."""
    semantic_runtime: bool = False
    """True where reset honours config.snap_sentence and config.commit_attention and takes
    `choice` (the paper's semantic model: ours and the FF-step ablation); export refuses
    them for the others rather than have them ignored."""
    reads_word_noise: bool = False
    """True where forward() adds a batch's WORD_NOISE to the word vectors (the trainer
    refuses TrainConfig.word_noise for the others rather than ignore it)."""

    def own(self, config: PolicyConfig, words: WordTable, loss: LossWeights | None) -> None:
        """Set what every single policy holds: its config, words, loss weights (`loss`, a
        variant's preset, replaces config.loss) and a fresh normalizer."""
        self.config = config
        self.words = words
        self.loss_weights = config.loss if loss is None else loss
        self.normalizer = Normalizer(N_DOF)

    @property
    def variant(self) -> str:
        return self.config.variant

    @property
    def phase_floor(self) -> float:
        """Least phase progress per step at run time, as a share of delta_phi."""
        return self.config.phase_floor

    @property
    def phase_ceiling(self) -> float:
        """Most phase progress per step at run time, as a share of delta_phi (0: no limit)."""
        return self.config.phase_ceiling

    def set_sentence_bank(self, sentences: Sequence[str]) -> None:
        self.bank = SentenceBank(sentences)

    def train(self, mode: bool = True) -> PolicyModule:
        self.bank.forget()  # its embeddings hold the sentence GRU's weights of now
        return super().train(mode)

    def encode_features(self, f: torch.Tensor) -> torch.Tensor:
        """Candidates (..., 5) = [class / 22, box] -> what the model sees (config.feature_dim)."""
        if self.config.class_encoding == "index":
            return f
        idx = (f[..., 0] * (N_CLASSES - 1)).round().long().clamp(0, N_CLASSES - 1)
        onehot = F.one_hot(idx, N_CLASSES).to(f.dtype)
        present = (f.abs().sum(-1, keepdim=True) > 0).to(f.dtype)  # empty slots stay zero
        return torch.cat([onehot * present, f[..., 1:]], dim=-1)  # (..., 27)

    def reset(
        self, features: np.ndarray, candidate_mask: np.ndarray, sentence: str, state: np.ndarray
    ) -> np.ndarray:
        raise NotImplementedError

    def act(self, state: np.ndarray, horizon: int = 20) -> ActOutput:
        raise NotImplementedError


def smooth_gripper(states: torch.Tensor, window: int) -> torch.Tensor:
    """Moving average of the gripper channel over time: (B, T, D) -> (B, T, D)."""
    if window <= 1:
        return states
    g = states[..., -1:].transpose(1, 2)  # (B, 1, T)
    g = F.pad(g, (window // 2, window // 2), mode="replicate")
    g = F.avg_pool1d(g, window, stride=1).transpose(1, 2)  # (B, T, 1)
    return torch.cat([states[..., :-1], g], dim=-1)


def step_targets(
    batch: dict[str, torch.Tensor],
    r: torch.Tensor,
    normalizer: Normalizer,
    target: str,
    gripper_smoothing: int,
) -> torch.Tensor:
    """What each step should send, indexed like r (B, T, D) normalized: y_{t+1} is the
    target after r_t. target "states": y = r (the next state); "commands": y_{t+1} = the
    expert's command sent after r_t (PolicyConfig.target; our servos lag the commands)."""
    if target != "commands":
        return r
    if COMMANDS not in batch:
        raise InvalidInputError("target 'commands' needs the batch key 'commands'")
    c = normalizer(smooth_gripper(batch[COMMANDS], gripper_smoothing))
    return torch.cat([r[:, :1], c[:, :-1]], dim=1)


def batch_targets(
    batch: dict[str, torch.Tensor], r: torch.Tensor, normalizer: Normalizer, config: PolicyConfig
) -> Targets:
    """What a batch says the model should output, for normalized states r (B, T, D)."""
    return Targets(
        y=step_targets(batch, r, normalizer, config.target, config.gripper_smoothing),
        phi=phase_targets(batch[K.LENGTH], r.shape[1]),
        mask=batch[K.MASK],
        length=batch[K.LENGTH],
        label=batch[K.ATTENTION_LABEL],
    )


def check_candidates(
    features: np.ndarray, candidate_mask: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Validate reset()'s candidates: (C, 5) float32 features and a (C,) bool mask."""
    f = np.asarray(features, dtype=np.float32)
    if f.ndim != 2 or f.shape[1] != 5:
        raise InvalidInputError(f"features must have shape (C, 5), got {f.shape}")
    m = np.asarray(candidate_mask, dtype=bool)
    if m.shape != (f.shape[0],):
        raise InvalidInputError(f"candidate_mask must have shape ({f.shape[0]},), got {m.shape}")
    return f, m


def check_state(state: np.ndarray) -> np.ndarray:
    """A finite (7,) robot state as float32."""
    s = np.asarray(state, dtype=np.float32)
    if s.shape != (N_DOF,) or not np.isfinite(s).all():
        raise InvalidInputError(f"state must be a finite ({N_DOF},) vector, got {s.shape}")
    return s


def uniform_attention(mask: np.ndarray) -> np.ndarray:
    """(C,) bool -> (C,) float32: 1/n on the n real candidates, 0 on empty slots."""
    m = np.asarray(mask, dtype=bool)
    n = int(m.sum())
    return (m / n if n else np.zeros(m.shape)).astype(np.float32)

"""Keys of a policy batch: the one narrow interface between the data and the model."""

from __future__ import annotations

from typing import Final

WORD_IDS: Final[str] = "word_ids"  # (B, L) long, 0 = padding / unknown word
WORD_MASK: Final[str] = "word_mask"  # (B, L) bool
FEATURES: Final[str] = "features"  # (B, C, 5) float: [class, x0, y0, x1, y1] per candidate
CANDIDATE_MASK: Final[str] = "candidate_mask"  # (B, C) bool, False = empty slot
ATTENTION_LABEL: Final[str] = "attention_label"  # (B,) long, the target's slot (-1: none)
STATES: Final[str] = "states"  # (B, T, 7) float, raw units, padded with the last state
COMMANDS: Final[str] = "commands"  # (B, T, 7) float: the expert's command after each state
OBSERVED_STATES: Final[str] = "observed_states"
"""(B, T, 7) float, optional: the states the controller is given, where training perturbs
them (langpolicy.policy.augment); targets always come from STATES / COMMANDS."""
WORD_NOISE: Final[str] = "word_noise"
"""(B, L, d) float, optional (training): offsets added to the frozen word vectors
(TrainConfig.word_noise, langpolicy.policy.augment.word_offsets); zero on padding."""
LOSS_STEPS: Final[str] = "loss_steps"
"""(B, K) long, optional (training): the time steps t (each with a successor t + 1) at which
the heads and the losses are evaluated, a random subset drawn by the trainer
(TrainConfig.loss_steps); without it every step counts."""
MASK: Final[str] = "mask"  # (B, T) bool, True on real steps
LENGTH: Final[str] = "length"  # (B,) long, T per sample

KEYS: Final[tuple[str, ...]] = (
    WORD_IDS,
    WORD_MASK,
    FEATURES,
    CANDIDATE_MASK,
    ATTENTION_LABEL,
    STATES,
    MASK,
    LENGTH,
)

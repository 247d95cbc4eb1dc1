"""VARIANTS: every model the tables compare, by name, with what it is and its loss preset.

Data only (the modules are named, not imported), so that PolicyConfig can check a name
against it; policy.variants.registry builds the models.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from langpolicy.errors import InvalidInputError, unknown
from langpolicy.policy.losses import LossWeights


@dataclass(frozen=True)
class Variant:
    """One registered model: how to build it, and what it is (for docs and tables)."""

    name: str
    module: str
    """The module (under langpolicy.policy.variants, or model for ours) holding `cls`."""
    cls: str
    summary: str
    loss: LossWeights | None = None
    """A loss preset that replaces PolicyConfig.loss (the loss-subset ablations)."""
    revision: int = 1
    """Bumped when what the variant trains changes at the same config; a table row's cache
    key covers it (langpolicy.reproduce.runs), so its old runs are not reused."""


_OURS = "langpolicy.policy.model"
_HERE = "langpolicy.policy.variants."
_NO_CONTROLLER_LOSSES = {"phase": 0.0, "weights": 0.0, "delta": 0.0}

VARIANTS: dict[str, Variant] = {
    v.name: v
    for v in (
        Variant("ours", _OURS, "LanguagePolicy", "the paper's model (Table 2 row 12)"),
        Variant(
            "loss-trajectory-only",
            _OURS,
            "LanguagePolicy",
            "ours trained on L_t alone (Table 2 row 1)",
            LossWeights(attention=0.0, **_NO_CONTROLLER_LOSSES),
        ),
        Variant(
            "loss-no-attention",
            _OURS,
            "LanguagePolicy",
            "ours with every controller loss but no L_a (Table 2 row 2)",
            LossWeights(attention=0.0),
        ),
        Variant(
            "loss-attention-trajectory",
            _OURS,
            "LanguagePolicy",
            "ours trained on L_a + L_t (Table 2 row 3)",
            LossWeights(**_NO_CONTROLLER_LOSSES),
        ),
        Variant(
            "ff-attention",
            _HERE + "ff_attention",
            "FFAttentionPolicy",
            "no attention: an MLP over all candidates and s gives e (Table 2 row 4)",
        ),
        Variant(
            "rnn-controller",
            _HERE + "rnn_controller",
            "RNNControllerPolicy",
            "attention kept; a 3-layer LSTM predicts the next configuration (Table 2 row 5)",
            revision=2,  # fits config.target (the commands) like ours, not the next state
        ),
        Variant(
            "ff-step",
            _HERE + "ff_step",
            "FFStepPolicy",
            "attention kept; an MLP replaces the motor primitive (Table 2 row 6)",
            revision=2,  # fits config.target (the commands) like ours, not the next state
        ),
        Variant(
            "full-rnn",
            _HERE + "full_rnn",
            "FullRNNPolicy",
            "baseline: a 3-layer LSTM on all candidates and s (Table 1)",
            revision=2,  # fits config.target (the commands) like ours, not the next state
        ),
        Variant(
            "pay-attention",
            _HERE + "pay_attention",
            "PayAttentionPolicy",
            "baseline: PayAttention!, the sentence parsed into a fixed alphabet (Table 1)",
            revision=2,  # fits config.target (the commands) like ours, not the next state
        ),
    )
}
"""Registering a variant: one module with a PolicyModule subclass taking (config, words,
loss), and one line here."""


class _Named(Protocol):
    @property
    def variant(self) -> str: ...

    @property
    def loss(self) -> LossWeights: ...


def check_variant(config: _Named) -> None:
    """InvalidInputError unless config.variant is registered (and leaves loss alone where
    the variant fixes it)."""
    if config.variant not in VARIANTS:
        raise unknown("variant", config.variant, VARIANTS)
    preset = VARIANTS[config.variant].loss
    if preset is not None and config.loss != LossWeights():
        raise InvalidInputError(
            f"variant {config.variant!r} fixes the loss weights to {preset}; leave "
            f"PolicyConfig.loss at its defaults, got {config.loss}"
        )

"""build_policy(config, words): the one way every caller builds a model of VARIANTS."""

from __future__ import annotations

import importlib
from collections.abc import Callable

from langpolicy.policy.base import PolicyModule
from langpolicy.policy.catalog import VARIANTS, Variant, check_variant
from langpolicy.policy.config import PolicyConfig
from langpolicy.policy.language import WordTable
from langpolicy.policy.losses import LossWeights

__all__ = ["VARIANTS", "Variant", "build_policy", "builder", "check_variant"]

Builder = Callable[[PolicyConfig, WordTable, "LossWeights | None"], PolicyModule]


def builder(variant: Variant) -> Builder:
    """The class `variant` names (its module is imported on first use)."""
    built: Builder = getattr(importlib.import_module(variant.module), variant.cls)
    return built


def build_policy(config: PolicyConfig, words: WordTable) -> PolicyModule:
    """The untrained model `config.variant` names (the one way every caller builds one)."""
    check_variant(config)
    variant = VARIANTS[config.variant]
    return builder(variant)(config, words, variant.loss)

"""The baselines and ablations of the paper's tables, each one module, registered in VARIANTS."""

from langpolicy.policy.variants.registry import VARIANTS, Variant, build_policy, check_variant

__all__ = ["VARIANTS", "Variant", "build_policy", "check_variant"]

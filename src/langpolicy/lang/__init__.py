"""Language: synonym vocabulary, sentence templates, task descriptions and the tokenizer."""

# The tokenizer is imported from its module (`from langpolicy.lang.tokenize import tokenize`)
# and not re-exported here, so that the function never shadows the submodule.

from langpolicy.lang.describe import (
    FEATURE_SET_NAMES,
    FEATURES,
    Description,
    count_reachable,
    describe_pick,
    describe_pour,
    feature_set_name,
    minimal_features,
)
from langpolicy.lang.vocabulary import HELDOUT_WORDS, SYNONYM_CLASSES, SynonymClass

__all__ = [
    "FEATURES",
    "FEATURE_SET_NAMES",
    "HELDOUT_WORDS",
    "SYNONYM_CLASSES",
    "Description",
    "SynonymClass",
    "count_reachable",
    "describe_pick",
    "describe_pour",
    "feature_set_name",
    "minimal_features",
]

"""Nouns for telling whether a word the parser never saw can name a cup or a bowl
(`grounding.noun_kind`): the classifier's own examples beyond the corpus's kind words, the
words for choosing its threshold, and held-out words for measuring it.

The parser's corpus keeps its ten other nouns (`slot_words.OTHER_NOUNS`): a longer list
there taught the parser to refuse the held-out bowl noun "vessel" (docs/grounding.md). These
lists train only the noun classifier, which reads MiniLM's last layer, not the parser. No
word is in two lists, and none of the validation or held-out words is a word of the
parser's corpus (`tests/lang/test_noun_words.py`)."""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Final

CONTAINER_EXAMPLES: Final[tuple[str, ...]] = (
    "jug",
    "pitcher",
    "bucket",
    "pan",
    "carafe",
    "jar",
    "mugs",
    "glasses",
    "dishes",
)
"""Words a person may use for a cup or a bowl on the table, beyond the corpus's cup and bowl
nouns (which hold "cups" and "bowls" already): positives of the classifier only."""

THING_EXAMPLES: Final[tuple[str, ...]] = (
    "plate", "sink", "table", "chair", "ball", "toy", "hammer", "keyboard", "towel",
    "napkin", "shoe", "hat", "lamp", "laptop", "cookie", "bread", "egg", "lemon", "rock",
    "brick", "coin", "key", "wallet", "scissors", "tape", "paper", "bag", "teapot",
    "kettle", "whisk", "spatula", "straw", "carrot", "pencil", "doll", "car", "dog", "cat",
    "plant", "flower", "shelf", "door", "mat", "lid", "pillow", "clock", "sock", "glove",
    "camera", "bell", "screwdriver", "wrench", "battery", "cable", "brush", "comb",
    "mirror", "ring", "watch", "tomato", "potato", "cheese", "sandwich", "pizza", "cake",
    "rope", "stick", "leaf", "shell", "stone",
)  # fmt: skip
"""Everyday things that are neither a cup nor a bowl, beyond the corpus's ten: negatives of
the classifier only. Kitchen things a person could pour into but would not call a bowl (a
teapot, a kettle) are here."""

NOUN_KIND_VALIDATION: Final[Mapping[str, tuple[str, ...]]] = MappingProxyType(
    {
        "cup": ("goblet", "flask", "chalice", "thermos", "tankard", "stein"),
        "bowl": ("pot", "trough", "pail", "tureen", "cauldron", "wok", "saucepan", "crock"),
        "thing": (
            "pen", "cloth", "saucer", "remote", "mouse", "toothbrush", "marker", "tissue",
            "pear", "charger", "cushion", "helmet", "puzzle", "dice", "magnet", "envelope",
            "sticker", "bracelet", "carton", "jacket",
        ),
    }
)  # fmt: skip
"""Words for choosing the classifier's threshold (and its layer and regularisation), by the
kind they name ("cup" and "bowl" nouns are containers): in none of the classifier's examples
and not among the held-out words below. The corpus's validation nouns are among them."""

NOUN_KIND_HELDOUT: Final[Mapping[str, tuple[str, ...]]] = MappingProxyType(
    {
        "cup": ("teacup", "demitasse", "wineglass", "cuppa"),
        "bowl": ("vessel", "casserole", "skillet", "ramekin", "porringer", "washtub"),
        "thing": (
            "sponge", "candle", "stapler", "tray", "ladle", "notebook", "pepper", "scarf",
            "ruler", "toaster", "hairbrush", "pineapple", "feather", "umbrella", "onion",
            "sneaker",
        ),
    }
)  # fmt: skip
"""Words for measuring the classifier (`benchmarks/grounding_eval.py`), written before it
was fit and never used to choose anything: the held-out cup and bowl nouns of the generator
("teacup", "vessel") and the held-out other nouns of the corpus ("sponge", "candle", ...)
with more of each kind."""

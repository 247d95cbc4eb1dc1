"""What the page accepts: the seed box and the sentence boxes, checked before any work with
a message a person can act on (a LangPolicyError, shown on the page)."""

from __future__ import annotations

from typing import Final

from langpolicy.constants import MAX_SEED
from langpolicy.errors import InvalidInputError
from langpolicy.lang.tokenize import check_sentence
from langpolicy.sim.seeds import validate_seed

MAX_CHARS: Final[int] = 300
"""The longest sentence the page takes: the policy reads a sentence of a few words, and
its tokenizer keeps at most a few dozen."""
SUBTASK_WORDS: Final[dict[str, str]] = {
    "pick": "which cup to pick up, e.g. 'pick up the red cup'",
    "pour": "where to pour and how much, e.g. 'pour some into the small bowl'",
}


def check_seed(value: object) -> int:
    """The seed box's value as an int in [0, MAX_SEED] (a gradio Number gives a float)."""
    if value is None or value == "":
        raise InvalidInputError(f"the seed box is empty; give an integer in [0, {MAX_SEED}]")
    if isinstance(value, float):
        if not value.is_integer():
            raise InvalidInputError(f"seed must be an integer in [0, {MAX_SEED}], got {value}")
        value = int(value)
    if isinstance(value, str):
        try:
            value = int(value.strip())
        except ValueError:
            raise InvalidInputError(
                f"seed must be an integer in [0, {MAX_SEED}], got {value!r}"
            ) from None
    return validate_seed(value)


def check_text(text: object, subtask: str) -> str:
    """A sentence box's text, stripped; empty, too long, or holding characters the policy
    cannot read (it reads English words of ASCII letters) is refused with what to say."""
    what = f"{subtask} sentence"
    if not isinstance(text, str) or not text.strip():
        raise InvalidInputError(f"the {what} is empty; say {SUBTASK_WORDS[subtask]}")
    text = text.strip()
    if len(text) > MAX_CHARS:
        raise InvalidInputError(
            f"the {what} has {len(text):,} characters; the robot reads at most {MAX_CHARS}: "
            f"say {SUBTASK_WORDS[subtask]}"
        )
    foreign = list(dict.fromkeys(c for c in text if not (c.isascii() and c.isprintable())))
    if foreign:
        shown = " ".join(repr(c) for c in foreign[:8])
        raise InvalidInputError(
            f"the {what} holds characters the robot cannot read ({shown}); it reads English "
            f"words of ASCII letters: say {SUBTASK_WORDS[subtask]}"
        )
    return check_sentence(text, what)

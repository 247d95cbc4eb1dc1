"""Tokenizer for instructions: lower-case ASCII words, at most `max_words` of them."""

from __future__ import annotations

import unicodedata
import warnings
from typing import Final

from langpolicy.errors import InvalidInputError

DEFAULT_MAX_WORDS: Final[int] = 15


class TruncationWarning(UserWarning):
    """An instruction had more words than the tokenizer keeps."""


def _clean(ch: str) -> str:
    if ch.isascii():
        return ch.lower() if ch.isalpha() else " "
    if ch.isalpha() or unicodedata.category(ch).startswith("M"):
        return ""  # non-ASCII letters and combining marks are dropped
    return " "


def tokenize(text: str, max_words: int = DEFAULT_MAX_WORDS) -> list[str]:
    """Split `text` into lower-case ASCII words.

    Every character that is not a letter becomes a space; non-ASCII letters (and combining
    marks) are dropped. Keeps the first `max_words` words, warning (`TruncationWarning`)
    when it drops any. An empty or letter-free text gives ``[]``.
    """
    if not isinstance(text, str):
        raise InvalidInputError(f"text must be a str, got {type(text).__name__}: {text!r}")
    if isinstance(max_words, bool) or not isinstance(max_words, int) or max_words < 1:
        raise InvalidInputError(f"max_words must be a positive int, got {max_words!r}")
    words = "".join(_clean(ch) for ch in text).split()
    if len(words) > max_words:
        warnings.warn(
            f"instruction has {len(words)} words; keeping the first {max_words}",
            TruncationWarning,
            stacklevel=2,
        )
        words = words[:max_words]
    return words


def check_sentence(text: object, what: str = "sentence") -> str:
    """`text`, or InvalidInputError when it holds no word the tokenizer keeps (ASCII letters):
    an empty sentence, punctuation alone, or a script the tokenizer drops, on which the
    policy would act as on silence. `what` names it in the message."""
    if not isinstance(text, str):
        raise InvalidInputError(f"the {what} must be a string, got {text!r}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a long sentence is truncated, not refused
        words = tokenize(text)
    if not words:
        shown = text if len(text) <= 60 else text[:57] + "..."
        raise InvalidInputError(
            f"the {what} {shown!r} holds no English word the policy reads (it keeps words of "
            "ASCII letters); say which object, e.g. 'pick up the green cup'"
        )
    return text

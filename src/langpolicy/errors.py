"""Project exceptions; messages name the bad value and what is allowed."""

from __future__ import annotations

from collections.abc import Iterable


class LangPolicyError(Exception):
    """Base class of every error raised on purpose by langpolicy."""


class InvalidInputError(LangPolicyError, ValueError):
    """A value given by the caller is malformed or out of range."""


class UnknownNameError(InvalidInputError, KeyError):
    """A name (object id, variant, option) is not one of the valid ones."""

    def __init__(self, what: str, name: object, valid: Iterable[object]) -> None:
        options = ", ".join(repr(v) for v in valid)
        super().__init__(f"unknown {what} {name!r}; valid: {options}")

    def __str__(self) -> str:  # KeyError would otherwise quote the message
        return str(self.args[0])


class CheckpointError(LangPolicyError):
    """A checkpoint is missing, corrupted, or of another model version or config."""


class PhysicsError(LangPolicyError, RuntimeError):
    """The simulation became invalid (NaN state, MuJoCo warning)."""


def unknown(what: str, name: object, valid: Iterable[object]) -> UnknownNameError:
    """Build the error for a name that is not among `valid`."""
    return UnknownNameError(what, name, valid)

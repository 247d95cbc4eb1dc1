"""`key=value` settings from the command line, typed like the config field they replace."""

from __future__ import annotations

from typing import Any

from langpolicy.errors import InvalidInputError


def split_override(pair: str) -> tuple[str, str]:
    """ "steps=7000" -> ("steps", "7000"); anything without "=" is an error."""
    key, sep, raw = pair.partition("=")
    if not sep or not key:
        raise InvalidInputError(f"override must look like key=value, got {pair!r}")
    return key, raw


def coerce_override(key: str, current: object, raw: str) -> Any:
    """`raw` as the type of the field's current value (bool, int, float; else the string)."""
    try:
        if isinstance(current, bool):
            if raw.lower() not in ("1", "true", "yes", "0", "false", "no"):
                raise ValueError(raw)
            return raw.lower() in ("1", "true", "yes")
        if isinstance(current, int):
            return int(raw)
        if isinstance(current, float):
            return float(raw)
    except ValueError:
        kind = {bool: "true or false", int: "an integer", float: "a number"}[type(current)]
        raise InvalidInputError(f"setting {key!r} takes {kind}, got {raw!r}") from None
    return raw

"""Argument types of the `langpolicy` command line: an error names what was wrong."""

from __future__ import annotations

import argparse


def seed_arg(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"seed must be an integer, got {text!r}") from None


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}")
    return value


def minutes_arg(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not value >= 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a number of minutes >= 0, got {text!r}")
    return value


DEFAULT_WORKERS = 2
"""Worker processes of every command that has --workers (the machine's two cores)."""


class DefaultsHelpFormatter(argparse.HelpFormatter):
    """Every option's help ends with its default, unless the help already speaks of it or
    there is none to show (required, a flag off by default, or no default)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        shown = action.default not in (None, False, argparse.SUPPRESS) and not action.required
        if shown and "default" not in text and (action.option_strings or action.nargs == "?"):
            text = f"{text} (default: %(default)s)".strip()
        return text


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose help shows the defaults; its subparsers are Parsers too (argparse
    gives add_subparsers the parser's own class)."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        kwargs.setdefault("formatter_class", DefaultsHelpFormatter)
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]

    def add_argument(self, *args: object, **kwargs: object) -> argparse.Action:
        # argparse prints no help line, so no default, for an option without help
        if not kwargs.get("help") and kwargs.get("default") not in (None, False):
            kwargs["help"] = "(default: %(default)s)"
        return super().add_argument(*args, **kwargs)  # type: ignore[arg-type]


def workers_arg(p: argparse.ArgumentParser, what: str = "worker processes") -> None:
    """--workers K, the same default everywhere."""
    p.add_argument("--workers", type=positive_int, default=DEFAULT_WORKERS, metavar="K", help=what)


def no_progress_arg(p: argparse.ArgumentParser) -> None:
    """--no-progress, on every command that draws a bar (-q implies it)."""
    p.add_argument("--no-progress", action="store_true", help="no progress bar")

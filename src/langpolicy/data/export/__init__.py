"""Dataset export to other tools' formats: one module per format (see docs/dataset.md)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Final

from langpolicy.errors import unknown

FORMATS: Final[tuple[str, ...]] = ("lerobot",)
"""The formats `langpolicy dataset export --format` writes."""


def export_dataset(fmt: str, source: Path, out: Path, **options: Any) -> Any:
    """Export the dataset at `source` to `out` in format `fmt` (one of FORMATS).

    Raises UnknownNameError listing the valid formats for any other `fmt`.
    """
    if fmt not in FORMATS:
        raise unknown("export format", fmt, FORMATS)
    from langpolicy.data.export.lerobot import export_lerobot

    return export_lerobot(source, out, **options)

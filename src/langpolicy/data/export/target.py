"""The output directory of an export: built in OUT.partial, renamed onto OUT when complete."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from langpolicy.data.schema import DatasetError

PARTIAL_SUFFIX = ".partial"


class ExportError(DatasetError):
    """An export cannot be made as asked (output in the way, unknown format, write failure)."""


def partial_path(out: Path) -> Path:
    return out.with_name(out.name + PARTIAL_SUFFIX)


def prepare_output(out: Path, overwrite: bool = False) -> Path:
    """Check that `out` may be written and return a fresh, empty OUT.partial to build in.

    A non-empty `out` is refused unless `overwrite`; a file at `out` (or above it) always is.
    An OUT.partial left by an interrupted export is removed: nothing in it was complete.
    """
    out = Path(out)
    for parent in (out, *out.parents):
        if parent.exists() and not parent.is_dir():
            raise ExportError(f"cannot write the export to {out}: {parent} is a file")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise ExportError(
            f"{out} exists and is not empty; give --overwrite to replace it, or choose "
            "another --out"
        )
    partial = partial_path(out)
    try:
        if partial.exists():
            shutil.rmtree(partial)
        partial.mkdir(parents=True)
    except OSError as err:
        raise ExportError(f"cannot create {partial}: {err.strerror or err}") from err
    return partial


def commit_output(partial: Path, out: Path) -> None:
    """Move the finished OUT.partial onto `out` (replacing what `prepare_output` allowed)."""
    old = out.with_name(out.name + f".old-{os.getpid()}")
    try:
        if out.exists():
            os.replace(out, old)
        os.replace(partial, out)
    except OSError as err:
        raise ExportError(f"cannot move {partial} to {out}: {err.strerror or err}") from err
    shutil.rmtree(old, ignore_errors=True)

"""Writing a small file so that a reader sees the old one or the whole new one, never part.

`replace_with(path, data)`: the bytes go to a temporary file beside `path` (the same
filesystem, so the rename is atomic), are fsynced, then renamed over `path`. On any error
the temporary file is removed and the error goes to the caller, who names it in its own
terms (a checkpoint, a run directory); `path` is left as it was.
"""

from __future__ import annotations

import os
from pathlib import Path


def replace_with(path: Path, data: bytes) -> None:
    """`data` to `path` atomically; the parent folder is made if missing."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise

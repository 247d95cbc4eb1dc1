"""atomic.replace_with: the whole new file or the old one, never part, and no temporary
file left behind, whether the write fails (OSError) or is interrupted."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from langpolicy import atomic


def test_the_new_bytes_replace_the_old_and_the_folder_is_made(tmp_path: Path) -> None:
    path = tmp_path / "sub" / "f.json"
    atomic.replace_with(path, b"one")
    atomic.replace_with(path, b"two")
    assert path.read_bytes() == b"two" and os.listdir(path.parent) == ["f.json"]


@pytest.mark.parametrize("error", [OSError(28, "No space left on device"), KeyboardInterrupt()])
def test_a_failed_or_interrupted_write_leaves_the_old_file_and_no_temporary(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, error: BaseException
) -> None:
    path = tmp_path / "f.json"
    path.write_bytes(b"old")

    def fail(fd: int) -> None:
        raise error

    monkeypatch.setattr(atomic.os, "fsync", fail)
    with pytest.raises(type(error)):
        atomic.replace_with(path, b"new")
    assert path.read_bytes() == b"old" and os.listdir(tmp_path) == ["f.json"]

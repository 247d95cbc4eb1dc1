"""The export's output directory: a non-empty OUT is refused unless --overwrite, a file in
the way always is, a stale OUT.partial is replaced, and the commit replaces OUT whole."""

from __future__ import annotations

from pathlib import Path

import pytest

from langpolicy.data.export.target import (
    ExportError,
    commit_output,
    partial_path,
    prepare_output,
)


def test_a_new_or_empty_out_is_accepted(tmp_path: Path) -> None:
    assert prepare_output(tmp_path / "a" / "b") == tmp_path / "a" / "b.partial"
    (tmp_path / "empty").mkdir()
    assert prepare_output(tmp_path / "empty").is_dir()


def test_a_non_empty_out_needs_overwrite(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "x").write_text("x")
    with pytest.raises(ExportError, match=r"not empty.*--overwrite"):
        prepare_output(out)
    assert prepare_output(out, overwrite=True) == partial_path(out)
    assert (out / "x").read_text() == "x"  # nothing is removed before the commit


def test_a_file_at_or_above_out_is_refused(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("f")
    for out in (tmp_path / "f", tmp_path / "f" / "sub"):
        with pytest.raises(ExportError, match="is a file"):
            prepare_output(out, overwrite=True)


def test_a_stale_partial_is_replaced_and_the_commit_replaces_out(tmp_path: Path) -> None:
    out = tmp_path / "out"
    stale = partial_path(out)
    stale.mkdir()
    (stale / "old").write_text("old")
    out.mkdir()
    (out / "previous").write_text("p")
    partial = prepare_output(out, overwrite=True)
    assert list(partial.iterdir()) == []
    (partial / "new").write_text("n")
    commit_output(partial, out)
    assert sorted(p.name for p in out.iterdir()) == ["new"]
    assert not partial.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["out"]

"""Every way the compiled GRU can be missing (no compiler, the C source not shipped or
unreadable, the compiler failing) falls back to nn.GRU with exactly one warning,
and the C source is found as package data."""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from importlib import resources
from pathlib import Path

import pytest

from langpolicy.policy import gru_native


@pytest.fixture
def fresh_kernel(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> Iterator[None]:
    """kernel() uncached, building into an empty cache dir; the cache is cleared after."""
    monkeypatch.setenv(gru_native.CACHE_ENV, str(tmp_path / "cache"))
    monkeypatch.delenv(gru_native.DISABLE_ENV, raising=False)
    gru_native.kernel.cache_clear()
    yield
    gru_native.kernel.cache_clear()


def _warnings_of_kernel() -> tuple[object, list[str]]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        lib = gru_native.kernel()
    return lib, [str(w.message) for w in caught if w.category is RuntimeWarning]


def test_the_c_source_is_package_data() -> None:
    source = resources.files("langpolicy.policy").joinpath("gru_kernel.c")
    assert b"gru_forward" in source.read_bytes()


@pytest.mark.usefixtures("fresh_kernel")
def test_no_compiler_falls_back_with_one_warning(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(gru_native, "_compiler", lambda: None)
    lib, messages = _warnings_of_kernel()
    assert lib is None
    assert len(messages) == 1 and "no C compiler" in messages[0]


@pytest.mark.usefixtures("fresh_kernel")
def test_a_missing_c_source_falls_back_with_one_warning(monkeypatch: pytest.MonkeyPatch) -> None:
    class Missing:
        def joinpath(self, name: str) -> Path:
            return Path("/nonexistent") / name

    monkeypatch.setattr(gru_native.resources, "files", lambda _pkg: Missing())
    lib, messages = _warnings_of_kernel()
    assert lib is None
    assert len(messages) == 1 and "gru_kernel.c" in messages[0]


@pytest.mark.usefixtures("fresh_kernel")
def test_a_failing_compiler_falls_back_with_one_warning(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    bad = tmp_path / "badcc"
    bad.write_text("#!/bin/sh\necho 'badcc: broken on purpose' >&2\nexit 1\n")
    bad.chmod(0o755)
    monkeypatch.setattr(gru_native, "_compiler", lambda: str(bad))
    lib, messages = _warnings_of_kernel()
    assert lib is None
    assert len(messages) == 1 and "broken on purpose" in messages[0]

"""serve/worker.py's job loop: every job ends with ("end", None) and then the heap is
trimmed, whatever the job did; `release_heap` reaches glibc's malloc_trim where there is
one."""

from __future__ import annotations

import platform
from typing import Any

import pytest

from langpolicy.errors import LangPolicyError
from langpolicy.serve import worker as W


class _FakeWorker:
    def __init__(self, fail: BaseException | None = None) -> None:
        self.fail = fail

    def scene(self, job: Any, send: Any) -> None:
        if self.fail is not None:
            raise self.fail
        send(("scene", {"seed": job.seed}))


class _Conn:
    """The worker's end of the pipe: what it sends goes into `events`, in order."""

    def __init__(self, events: list[Any]) -> None:
        self.events = events

    def send(self, message: Any) -> None:
        self.events.append(message)

    def poll(self) -> bool:
        return False


@pytest.mark.parametrize(
    "fail, last_before_end",
    [
        (None, ("scene", {"seed": 3})),
        (LangPolicyError("no such seed"), ("error", "no such seed")),
    ],
)
def test_each_job_ends_then_the_heap_is_trimmed(
    monkeypatch: pytest.MonkeyPatch, fail: BaseException | None, last_before_end: Any
) -> None:
    events: list[Any] = []
    monkeypatch.setattr(W, "release_heap", lambda: events.append("trim") or True)
    W._serve_job(_FakeWorker(fail), W.SceneJob(3, "oracle"), _Conn(events))  # type: ignore[arg-type]
    assert events == [last_before_end, ("end", None), "trim"]


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="malloc_trim is glibc's")
def test_release_heap_calls_malloc_trim_under_glibc() -> None:
    assert W.release_heap() is True


def test_without_malloc_trim_release_heap_says_so(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(W, "_malloc_trim", lambda: None)
    assert W.release_heap() is False

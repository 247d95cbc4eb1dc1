"""The episode queue's worker processes, with a light worker in place of the policy's: a
job's messages stream back in order; a worker that dies mid-job is reported and replaced;
a page that stops listening cancels its job and leaves nothing behind for the next one; a
worker that cannot start fails the pool with its reason."""

from __future__ import annotations

import os
import time
from typing import Any

import pytest

from langpolicy.serve.pool import EpisodePool, ServeError
from langpolicy.serve.worker import EpisodeJob, WorkerSettings

SETTINGS = WorkerSettings(model="unused")


def job(frames: int, pick: str = "grab the red cup") -> EpisodeJob:
    """`frames` film frames; pick "die" kills the worker after the first."""
    return EpisodeJob(frames, pick, "", "oracle", 0.6, "")


def counting_worker(settings: WorkerSettings, conn: Any, parent: int) -> None:
    conn.send(("ready", os.getpid()))
    while (item := conn.recv()) is not None:
        if item == "cancel":
            continue
        for k in range(item.seed):
            if conn.poll() and conn.recv() == "cancel":
                conn.send(("error", "cancelled"))
                break
            conn.send(("frame", (os.getpid(), item.pick, k)))
            if item.pick == "die":
                os._exit(3)
            time.sleep(0.02)
        conn.send(("end", None))


def failing_worker(settings: WorkerSettings, conn: Any, parent: int) -> None:
    conn.send(("init_error", "no policy at unused"))


@pytest.fixture
def pool() -> Any:
    p = EpisodePool(SETTINGS, 1, target=counting_worker)
    yield p
    p.close()


def test_a_jobs_messages_stream_in_order_and_end(pool: EpisodePool) -> None:
    messages = list(pool.run(job(3)))
    assert [m[0] for m in messages] == ["frame", "frame", "frame", "end"]
    assert [m[1][2] for m in messages[:3]] == [0, 1, 2]


def test_a_worker_that_dies_is_reported_and_replaced(pool: EpisodePool) -> None:
    (old,) = pool.pids
    messages = list(pool.run(job(5, "die")))
    assert messages[-2:] == [
        ("error", "the episode's process died; a new one is starting"),
        ("end", None),
    ]
    after = list(pool.run(job(2)))  # waits for the replacement
    assert [m[0] for m in after] == ["frame", "frame", "end"]
    assert after[0][1][0] != old


def test_a_page_that_stops_listening_cancels_its_job(pool: EpisodePool) -> None:
    stream = pool.run(job(1000, "long"))
    assert next(stream)[0] == "frame"
    stream.close()  # the page went away after one frame
    messages = list(pool.run(job(2, "next")))  # the same (only) worker, once drained
    assert [m[1][1] for m in messages if m[0] == "frame"] == ["next", "next"]
    assert messages[-1] == ("end", None)


def test_a_worker_that_cannot_start_fails_the_pool_with_its_reason() -> None:
    with pytest.raises(ServeError, match="an episode worker could not start: no policy at unused"):
        EpisodePool(SETTINGS, 2, target=failing_worker)

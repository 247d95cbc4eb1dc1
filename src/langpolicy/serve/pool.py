"""The episode queue's workers: one spawn process per core, each running one job at a time.

The page limits how many jobs run at once to the number of workers (its queue holds the
rest and shows each waiting user its place), so `run` always finds a worker free. A job's
messages stream back as they come; a page that stops listening gets its episode cancelled,
and a worker that dies is replaced: the server keeps serving.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import queue
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, Final

from langpolicy.errors import LangPolicyError
from langpolicy.serve.worker import EpisodeJob, SceneJob, WorkerSettings, worker_main

START_TIMEOUT_S: Final[float] = 300.0
"""A worker loads torch, MiniLM, the policy and the detector: slow on a loaded machine."""
POLL_S: Final[float] = 0.5


class ServeError(LangPolicyError):
    """The episode workers could not start."""


@dataclass
class _Worker:
    proc: Any
    conn: Any


class EpisodePool:
    """`workers` processes for `settings`; `run(job)` yields (kind, payload) messages up to
    and including ("end", None)."""

    def __init__(
        self,
        settings: WorkerSettings,
        workers: int,
        target: Callable[[WorkerSettings, Any, int], None] = worker_main,
    ) -> None:
        """`target(settings, conn, parent_pid)` is the worker's main (tests give a light one)."""
        self.settings = settings
        self._target = target
        self._ctx = mp.get_context("spawn")
        self._idle: queue.Queue[_Worker] = queue.Queue()
        self._all: list[_Worker] = []
        self._lock = threading.Lock()
        self.closed = False
        try:
            for w in [self._start() for _ in range(workers)]:
                self._await_ready(w)
                self._idle.put(w)
        except BaseException:
            self.close()
            raise

    @property
    def pids(self) -> list[int]:
        with self._lock:
            return [int(w.proc.pid) for w in self._all if w.proc.pid is not None]

    def _start(self) -> _Worker:
        mine, theirs = self._ctx.Pipe()
        proc = self._ctx.Process(
            target=self._target, args=(self.settings, theirs, os.getpid()), daemon=True
        )
        old = signal.getsignal(signal.SIGINT)
        in_main = threading.current_thread() is threading.main_thread()
        if in_main:
            signal.signal(signal.SIGINT, signal.SIG_IGN)  # inherited: Ctrl-C is the server's
        try:
            proc.start()
        finally:
            if in_main:
                signal.signal(signal.SIGINT, old)
        theirs.close()
        w = _Worker(proc, mine)
        with self._lock:
            self._all.append(w)
        return w

    def _await_ready(self, w: _Worker) -> None:
        waited = 0.0
        while not w.conn.poll(POLL_S):
            waited += POLL_S
            if not w.proc.is_alive() or waited > START_TIMEOUT_S:
                raise ServeError(f"an episode worker did not start (exit code {w.proc.exitcode})")
        kind, value = w.conn.recv()
        if kind != "ready":
            raise ServeError(f"an episode worker could not start: {value}")

    def run(self, job: SceneJob | EpisodeJob) -> Iterator[tuple[str, Any]]:
        """The job's messages as the worker sends them, ending with ("end", None)."""
        if self.closed:
            raise ServeError("the server is shutting down")
        try:
            w = self._idle.get(timeout=START_TIMEOUT_S)
        except queue.Empty:
            raise ServeError("no episode worker is free; try again in a minute") from None
        state = "running"  # -> "ended" (give the worker back) or "died" (replaced)
        try:
            w.conn.send(job)
            while True:
                msg = self._receive(w)
                if msg is None:  # the worker died: replace it, say so on the page
                    state = "died"
                    threading.Thread(target=self._replace, args=(w,), daemon=True).start()
                    yield ("error", "the episode's process died; a new one is starting")
                    yield ("end", None)
                    return
                if msg[0] == "end":
                    state = "ended"
                yield msg
                if state == "ended":
                    return
        except (BrokenPipeError, OSError):  # it died before it took the job
            state = "died"
            threading.Thread(target=self._replace, args=(w,), daemon=True).start()
            yield ("error", "the episode's process died; a new one is starting")
            yield ("end", None)
        finally:
            if state == "ended":
                self._idle.put(w)
            elif state == "running":  # the page stopped listening mid-episode
                threading.Thread(target=self._drain, args=(w,), daemon=True).start()

    def _receive(self, w: _Worker) -> tuple[str, Any] | None:
        while not w.conn.poll(POLL_S):
            if not w.proc.is_alive():
                return None
        try:
            msg: tuple[str, Any] = w.conn.recv()
        except (EOFError, OSError):
            return None
        return msg

    def _drain(self, w: _Worker) -> None:
        """Cancel the episode, read its last messages, and give the worker back."""
        try:
            w.conn.send("cancel")
            while (msg := self._receive(w)) is not None and msg[0] != "end":
                pass
        except (BrokenPipeError, OSError):
            msg = None
        if msg is None:
            self._replace(w)
        else:
            self._idle.put(w)

    def _replace(self, w: _Worker) -> None:
        with self._lock:
            if w in self._all:
                self._all.remove(w)
        w.proc.join(timeout=1)
        if self.closed:
            return
        fresh = self._start()
        try:
            self._await_ready(fresh)
        except ServeError as err:
            print(f"langpolicy serve: {err}", file=sys.stderr, flush=True)
            return
        self._idle.put(fresh)

    def close(self) -> None:
        self.closed = True
        with self._lock:
            workers = list(self._all)
        for w in workers:
            with contextlib.suppress(BrokenPipeError, OSError):
                w.conn.send(None)
        for w in workers:
            w.proc.join(timeout=5)
            if w.proc.is_alive():
                w.proc.kill()

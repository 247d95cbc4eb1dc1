"""Worker processes that fail loudly: a pool of spawn processes for `evaluate` and `generate`.

Unlike multiprocessing.Pool (which respawns a worker that dies in its initializer, forever)
and concurrent.futures (whose initializer failures print tracebacks), a WorkerPool:

- raises WorkerError, naming the worker and its exit code or signal, as soon as a worker
  fails to start or dies (checked every half second), and stops the others;
- starts its workers with SIGINT ignored, so Ctrl-C reaches the parent alone, which stops
  them (no traceback from a worker);
- has workers that exit by themselves once the parent is gone (kill -9, segfault), so none
  is left orphaned.

A LangPolicyError raised by the work function comes back as a LangPolicyError with the same
message; any other exception as a WorkerError naming its type (the worker prints its
traceback, as a bug's).
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import queue
import signal
import time
import traceback
from collections.abc import Callable, Iterable, Iterator
from typing import Any, Final

from langpolicy.errors import LangPolicyError

POLL_S: Final[float] = 0.5
"""How often the parent checks its workers while it waits, and a worker its parent."""


class WorkerError(LangPolicyError):
    """A worker process failed to start, died, or raised an unexpected exception."""


def _signal_name(code: int) -> str:
    try:
        return signal.Signals(-code).name
    except ValueError:
        return f"signal {-code}"


def _worker_main(
    init: Callable[..., Any],
    init_args: tuple[Any, ...],
    run: Callable[[Any, Any], Any],
    tasks: Any,
    results: Any,
    parent: int,
) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    pid = os.getpid()
    try:
        state = init(*init_args)
    except BaseException as err:
        results.put(("init_error", pid, None, _describe(err)))
        return
    while True:
        if os.getppid() != parent:  # the parent died: do not linger as an orphan
            results.cancel_join_thread()  # nobody reads what is queued: exit at once
            return
        try:
            msg = tasks.get(timeout=POLL_S)
        except queue.Empty:
            continue
        if msg is None:
            return
        key, item = msg
        try:
            out = run(state, item)
        except LangPolicyError as err:
            results.put(("error", pid, key, str(err)))
        except BaseException as err:
            traceback.print_exc()
            results.put(("crash", pid, key, _describe(err)))
        else:
            results.put(("ok", pid, key, out))


def _describe(err: BaseException) -> str:
    if isinstance(err, LangPolicyError):
        return str(err)
    return f"{type(err).__name__}: {err}"


class WorkerPool:
    """`workers` spawn processes; each runs ``state = init(*init_args)`` once, then
    ``run(state, item)`` per submitted item. `what` names the work in messages."""

    def __init__(
        self,
        workers: int,
        init: Callable[..., Any],
        init_args: tuple[Any, ...],
        run: Callable[[Any, Any], Any],
        what: str = "worker process",
    ) -> None:
        self.what = what
        ctx = mp.get_context("spawn")
        self._tasks: Any = ctx.Queue()
        self._results: Any = ctx.Queue()
        self._running: dict[Any, int | None] = {}  # key -> pid (None until known)
        self.procs = [
            ctx.Process(
                target=_worker_main,
                args=(init, init_args, run, self._tasks, self._results, os.getpid()),
                daemon=True,
            )
            for _ in range(workers)
        ]
        old = signal.signal(signal.SIGINT, signal.SIG_IGN)  # inherited through exec
        try:
            for p in self.procs:
                p.start()
        finally:
            signal.signal(signal.SIGINT, old)
        self.closed = False
        self._interrupted = False
        self._old_handler = self._catch_ctrl_c()

    def _catch_ctrl_c(self) -> Any:
        """While the pool is open, Ctrl-C only sets a flag, and the wait for results raises
        KeyboardInterrupt at its next check (every POLL_S): raised by the signal handler
        itself, it could land inside a finalizer (a weakref callback run by the garbage
        collector), where Python prints it as "Exception ignored" and swallows it."""
        previous = signal.getsignal(signal.SIGINT)
        if previous == signal.SIG_IGN:
            return None

        def on_ctrl_c(signum: int, frame: Any) -> None:
            self._interrupted = True

        try:
            signal.signal(signal.SIGINT, on_ctrl_c)
        except ValueError:  # not the main thread: Ctrl-C does not reach this pool
            return None
        return previous

    @property
    def busy(self) -> int:
        """Items submitted and not yet returned."""
        return len(self._running)

    @property
    def window(self) -> int:
        """Items worth having in flight: two a worker, so none waits for the parent."""
        return 2 * len(self.procs)

    def submit(self, key: Any, item: Any) -> None:
        self._running[key] = None
        self._tasks.put((key, item))

    def next_result(self) -> tuple[Any, Any]:
        """The next finished (key, result); raises as the module says."""
        if not self._running:
            raise WorkerError(f"no {self.what} item is running")
        while True:
            if self._interrupted:
                self._interrupted = False
                raise KeyboardInterrupt
            try:
                kind, pid, key, value = self._results.get(timeout=POLL_S)
            except queue.Empty:
                self._check_alive()
                continue
            if kind == "ok":
                self._running.pop(key, None)
                return key, value
            self.close()
            if kind == "init_error":
                raise WorkerError(f"the {self.what} with pid {pid} could not start: {value}")
            if kind == "error":
                raise LangPolicyError(value)
            raise WorkerError(f"the {self.what} with pid {pid} failed on {key!r}: {value}")

    def _check_alive(self) -> None:
        dead = [p for p in self.procs if p.exitcode is not None]
        if not dead:
            return
        with contextlib.suppress(queue.Empty):  # a last message sent before it exited
            kind, pid, key, value = self._results.get(timeout=POLL_S)
            self._results.put((kind, pid, key, value))
            return
        p = dead[0]
        code = p.exitcode or 0
        how = f"was killed by {_signal_name(code)}" if code < 0 else f"exited with status {code}"
        unfinished = len(self._running)
        self.close()
        raise WorkerError(
            f"the {self.what} with pid {p.pid} {how} ({unfinished} item(s) unfinished); "
            "stopped every worker"
        )

    def results(self) -> Iterator[tuple[Any, Any]]:
        while self._running:
            yield self.next_result()

    def map_unordered(
        self, items: Iterable[tuple[Any, Any]], window: int | None = None
    ) -> Iterator[tuple[Any, Any]]:
        """(key, result) for every (key, item), as they finish, `window` in flight at most."""
        return map_unordered(self, items, window or self.window)

    def close(self, timeout: float = 5.0) -> None:
        """Stop every worker (asking first, then SIGTERM, then SIGKILL) and wait for them."""
        if self.closed:
            return
        self.closed = True
        if self._old_handler is not None:
            with contextlib.suppress(ValueError):
                signal.signal(signal.SIGINT, self._old_handler)
        alive = [p for p in self.procs if p.is_alive()]
        if self._running:  # unfinished work: do not wait for it
            for p in alive:
                p.terminate()
        else:
            for _ in alive:
                with contextlib.suppress(Exception):
                    self._tasks.put(None)
        deadline = time.monotonic() + timeout
        for p in self.procs:
            p.join(max(0.0, deadline - time.monotonic()))
            if p.is_alive():
                p.terminate()
                p.join(1.0)
            if p.is_alive():
                p.kill()
                p.join(1.0)
        self._running.clear()
        for q in (self._tasks, self._results):
            q.cancel_join_thread()
            q.close()

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def map_unordered(
    pool: Any, items: Iterable[tuple[Any, Any]], limit: int
) -> Iterator[tuple[Any, Any]]:
    """(key, result) for every (key, item) through `pool` (submit, busy, next_result), as
    they finish, `limit` in flight at most."""
    pending = iter(items)
    exhausted = False
    while True:
        while not exhausted and pool.busy < limit:
            nxt = next(pending, None)
            if nxt is None:
                exhausted = True
                break
            pool.submit(*nxt)
        if not pool.busy:
            return
        yield pool.next_result()

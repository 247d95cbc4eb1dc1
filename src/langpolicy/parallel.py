"""Run tasks over a backend: local worker processes (langpolicy.workers) or a Ray cluster.

`generate` and `evaluate` hand their work to `open_pool`, which returns one interface
(submit / busy / next_result / map_unordered / close) whichever backend runs it; the caller
alone writes the results, so the files are written exactly as with the local backend
(atomically, journaled, resumable) and do not depend on where a task ran.

With Ray, each item (a seed of `generate`, an episode of `evaluate`) is one Ray task.
A task whose worker process or node dies is run again by Ray (`max_retries`); a worker
process keeps its `init` state (the simulator, the loaded policy) between the tasks it runs.
Ray is an optional dependency (`pip install 'langpolicy[ray]'`).
"""

from __future__ import annotations

import contextlib
import contextvars
import os
import socket
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any, Final, NamedTuple, Protocol

from langpolicy.errors import LangPolicyError, unknown
from langpolicy.workers import POLL_S, WorkerError, WorkerPool, map_unordered

BACKENDS: Final[tuple[str, ...]] = ("local", "ray")
TASK_RETRIES: Final[int] = 3
"""How often Ray runs a task again whose worker process or node died."""
CONNECT_TIMEOUT_S: Final[float] = 10.0
"""How long a HOST:PORT Ray address may take to accept a connection."""
RAY_MISSING: Final[str] = "the ray backend needs Ray: pip install 'langpolicy[ray]'"


class BackendError(LangPolicyError):
    """The backend cannot run: Ray missing, its address unreachable, or a bad option."""


@dataclass(frozen=True)
class Backend:
    """Where tasks run. kind: "local" (processes of this machine) or "ray"; address (ray):
    None starts a Ray instance on this machine, "auto" joins the one running here (or
    $RAY_ADDRESS), "HOST:PORT" a cluster's head."""

    kind: str = "local"
    address: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in BACKENDS:
            raise unknown("backend", self.kind, BACKENDS)
        if self.address is not None and self.kind != "ray":
            raise BackendError(f"a Ray address ({self.address!r}) needs --backend ray")
        if self.address not in (None, "auto"):
            _split_address(self.address)

    @property
    def is_local(self) -> bool:
        return self.kind == "local"


LOCAL: Final[Backend] = Backend()
_CURRENT: contextvars.ContextVar[Backend] = contextvars.ContextVar("backend", default=LOCAL)


def current_backend() -> Backend:
    """The backend of `use_backend` (reproduce sets it for every stage), else local."""
    return _CURRENT.get()


@contextlib.contextmanager
def use_backend(backend: Backend) -> Iterator[Backend]:
    """Run `generate` and `evaluate` calls inside the block on `backend` unless they name one."""
    token = _CURRENT.set(backend)
    try:
        yield backend
    finally:
        _CURRENT.reset(token)


class Pool(Protocol):
    """What `generate` and `evaluate` need of a pool of workers (WorkerPool's interface)."""

    @property
    def busy(self) -> int: ...
    @property
    def window(self) -> int: ...
    def submit(self, key: Any, item: Any) -> None: ...
    def next_result(self) -> tuple[Any, Any]: ...
    def map_unordered(
        self, items: Iterable[tuple[Any, Any]], window: int | None = None
    ) -> Iterator[tuple[Any, Any]]: ...
    def close(self) -> None: ...
    def __enter__(self) -> Pool: ...
    def __exit__(self, *exc: object) -> None: ...


class Job(NamedTuple):
    """What every worker runs: ``state = init(*init_args)`` once, then ``run(state, item)``
    per item; `what` names the workers in messages."""

    init: Callable[..., Any]
    init_args: tuple[Any, ...]
    run: Callable[[Any, Any], Any]
    what: str = "worker process"


def open_pool(backend: Backend, workers: int, job: Job) -> Pool:
    """`workers` local processes, or Ray tasks `workers` at a time (see the module)."""
    if backend.is_local:
        return WorkerPool(workers, *job)
    return RayPool(backend, workers, job)


# --- Ray --------------------------------------------------------------------------------------
def _split_address(address: str) -> tuple[str, int]:
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise BackendError(
            f"a Ray address is auto or HOST:PORT (e.g. 10.0.0.5:6379), got {address!r}"
        )
    return host, int(port)


def _import_ray() -> Any:
    try:
        import ray
    except ImportError:
        raise BackendError(RAY_MISSING) from None
    return ray


def connect(backend: Backend) -> Any:
    """The `ray` module, connected as `backend.address` says (a session already started in
    this process, by a test or a notebook, is used as it is)."""
    ray = _import_ray()
    if ray.is_initialized():
        return ray
    address = backend.address
    if address not in (None, "auto"):
        host, port = _split_address(address)
        try:  # ray.init would retry an address nobody answers for a long while
            socket.create_connection((host, port), timeout=CONNECT_TIMEOUT_S).close()
        except OSError as err:
            raise BackendError(
                f"no Ray cluster answers at {address} within {CONNECT_TIMEOUT_S:.0f} s ({err}); "
                "start one with `ray start --head` and pass its address, or use --ray-address auto"
            ) from None
    env = {"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    try:
        ray.init(
            address=address,
            include_dashboard=False,
            log_to_driver=True,
            runtime_env={"env_vars": env},
            logging_level="WARNING",
        )
    except (ConnectionError, RuntimeError, ValueError) as err:
        raise BackendError(
            f"cannot connect to Ray at {address or 'a new local instance'}: {err}"
        ) from None
    return ray


_STATES: dict[str, Any] = {}
"""A Ray worker process's `init` states, by init function and arguments."""


def _state_of(init: Callable[..., Any], init_args: tuple[Any, ...]) -> Any:
    key = f"{init.__module__}.{init.__qualname__}{init_args!r}"
    if key not in _STATES:
        _STATES[key] = init(*init_args)
    return _STATES[key]


def _ray_task(
    init: Callable[..., Any], init_args: tuple[Any, ...], run: Callable[[Any, Any], Any], item: Any
) -> tuple[str, Any]:
    """One item on a Ray worker: ("ok", result) or ("error", message) for a LangPolicyError,
    which is the item's answer (as with local workers), not a failure to retry."""
    try:
        return "ok", run(_state_of(init, init_args), item)
    except LangPolicyError as err:
        return "error", str(err)


class RayPool:
    """Items as Ray tasks, at most `workers` submitted at once; results in the order they
    finish. Unlike local workers, a submitted Ray task starts as soon as the cluster has a
    free CPU, so a queue beyond `workers` would run more than `workers` at a time."""

    def __init__(self, backend: Backend, workers: int, job: Job) -> None:
        self.ray = connect(backend)
        self.what = job.what
        self.size = workers
        self._call = (job.init, job.init_args, job.run)
        self._task = self.ray.remote(num_cpus=1, max_retries=TASK_RETRIES)(_ray_task)
        self._running: dict[Any, Any] = {}  # ObjectRef -> key
        self.closed = False

    @property
    def busy(self) -> int:
        return len(self._running)

    @property
    def window(self) -> int:
        return self.size

    def submit(self, key: Any, item: Any) -> None:
        self._running[self._task.remote(*self._call, item)] = key

    def next_result(self) -> tuple[Any, Any]:
        if not self._running:
            raise WorkerError(f"no {self.what} item is running")
        ready: list[Any] = []
        while not ready:
            ready, _ = self.ray.wait(list(self._running), num_returns=1, timeout=POLL_S)
        ref = ready[0]
        key = self._running.pop(ref)
        try:
            kind, value = self.ray.get(ref)
        except self.ray.exceptions.RayError as err:
            self.close()
            raise WorkerError(
                f"the {self.what} running {key!r} failed on Ray ({TASK_RETRIES} retries): "
                f"{type(err).__name__}: {str(err).strip().splitlines()[-1]}"
            ) from None
        if kind == "error":
            self.close()
            raise LangPolicyError(value)
        return key, value

    def map_unordered(
        self, items: Iterable[tuple[Any, Any]], window: int | None = None
    ) -> Iterator[tuple[Any, Any]]:
        return map_unordered(self, items, window or self.window)

    def close(self) -> None:
        """Cancel what is still queued or running (the Ray session stays, for the next pool)."""
        if self.closed:
            return
        self.closed = True
        for ref in self._running:
            with contextlib.suppress(Exception):
                self.ray.cancel(ref, force=True)
        self._running.clear()

    def __enter__(self) -> RayPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

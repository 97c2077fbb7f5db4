"""Running tasks on an engine: local processes (concurrent.futures) or a Dask cluster.

Both give the standard futures interface: a :class:`~concurrent.futures.ProcessPoolExecutor`
locally, ``distributed.Client.get_executor()`` on Dask (an existing engine, not a scheduler of
our own). :func:`run_tasks` keeps a bounded number of tasks in flight, hands each result to
the caller (which may add new tasks: a point's trials once its plan is back), and deals with
workers that die: the task is retried once, alone (so a task that kills its worker cannot
take an innocent one down with it twice), and then given up as failed. Nothing here stops
because a task failed.
"""

from __future__ import annotations

import logging
import signal
import time
from collections import deque
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from importlib import metadata
from typing import Any, Generic, Protocol, TypeVar

from commsnav.core.errors import CommsnavError

T = TypeVar("T")
R = TypeVar("R")

IN_FLIGHT_PER_SLOT = 2  # tasks submitted per worker slot, so a worker never waits for the client
CONNECT_TIMEOUT = 10.0  # s to reach a Dask scheduler
WORKER_WAIT = 60.0  # s to wait for the first Dask worker
SLOTS_REFRESH = 5.0  # s between asking the scheduler how many worker threads there are


class EngineError(CommsnavError):
    """The engine cannot be used: no scheduler at the address, no workers, wrong versions (exit 2)."""


class Engine(Protocol):
    """Where tasks run."""

    description: dict[str, Any]

    @property
    def slots(self) -> int:
        """How many tasks run at once."""
        ...

    def submit(self, fn: Callable[[Any], Any], task: Any) -> Future[Any]:
        """Start ``fn(task)``."""
        ...

    def lost(self, exc: BaseException) -> bool:
        """Whether an exception means the engine lost its workers (and must be renewed)."""
        ...

    def renew(self) -> None:
        """Replace lost workers (called when no task is in flight)."""
        ...

    def close(self, cancel: bool) -> None:
        """Stop (cancelling what has not started when ``cancel``)."""
        ...


def _ignore_ctrl_c() -> None:
    """Worker processes leave Ctrl-C to the client, which stops them (no traceback from each)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class LocalEngine:
    """Local worker processes: a ProcessPoolExecutor, replaced when a worker dies."""

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self.description: dict[str, Any] = {"engine": "local", "workers": workers}
        self._pool = self._new_pool()

    def _new_pool(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(max_workers=self.workers, initializer=_ignore_ctrl_c)

    @property
    def slots(self) -> int:
        """The number of processes."""
        return self.workers

    def submit(self, fn: Callable[[Any], Any], task: Any) -> Future[Any]:
        """Start ``fn(task)`` in a worker process."""
        return self._pool.submit(fn, task)

    def lost(self, exc: BaseException) -> bool:
        """A dead worker breaks the whole pool."""
        return isinstance(exc, BrokenProcessPool)

    def renew(self) -> None:
        """A new pool for the broken one."""
        self._pool.shutdown(wait=False, cancel_futures=True)
        self._pool = self._new_pool()

    def close(self, cancel: bool) -> None:
        """Shut the pool down; with ``cancel`` (Ctrl-C) stop the running tasks too."""
        if not cancel:
            self._pool.shutdown(wait=True)
            return
        terminate = getattr(self._pool, "terminate_workers", None)  # Python 3.14
        if terminate is not None:
            terminate()
            return
        processes = list((getattr(self._pool, "_processes", None) or {}).values())
        self._pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.terminate()  # what they were running is not saved, and runs again on resume


class DaskEngine:
    """A Dask cluster through ``Client.get_executor()``: a local one we start, or a scheduler's."""

    def __init__(self, cluster: str | None = None, scheduler: str | None = None) -> None:
        """Start a local cluster (``cluster="local:N"``) or connect to ``scheduler``.

        Raises:
            EngineError: distributed is not installed, the scheduler cannot be reached, no
                worker joins, or a worker runs another commsnav.
        """
        try:
            import dask
            from distributed import Client, LocalCluster
        except ModuleNotFoundError:
            raise EngineError(
                "--cluster and --scheduler need Dask: pip install 'commsnav[cluster]'"
            ) from None
        self._cluster: Any = None
        if cluster is not None:
            workers = parse_local(cluster)
            # a worker that dies fails its task at once; run_tasks retries it once, alone
            with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
                self._cluster = LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                    dashboard_address=None, silence_logs=logging.CRITICAL,
                )
            self._client: Any = Client(self._cluster)
            self.description: dict[str, Any] = {"engine": "dask", "cluster": f"local:{workers}"}
        else:
            try:
                self._client = Client(scheduler, timeout=CONNECT_TIMEOUT)
            except (OSError, TimeoutError, ValueError) as exc:
                raise EngineError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
            self.description = {"engine": "dask", "scheduler": scheduler}
        try:
            self._client.wait_for_workers(1, timeout=WORKER_WAIT)
        except TimeoutError:
            self.close(cancel=True)
            raise EngineError(f"no Dask worker joined within {WORKER_WAIT:.0f} s") from None
        self._check_versions()
        self._asked, self._slots = -SLOTS_REFRESH, 1
        self._executor: Executor = self._client.get_executor(pure=False)
        self.description["workers"] = self.slots

    @property
    def slots(self) -> int:
        """Threads over all workers (asked again every few seconds: workers may come and go)."""
        now = time.monotonic()
        if now - self._asked > SLOTS_REFRESH:
            self._slots = max(1, sum(self._client.nthreads().values()))
            self._asked = now
        return self._slots

    def submit(self, fn: Callable[[Any], Any], task: Any) -> Future[Any]:
        """Submit ``fn(task)`` to the cluster."""
        return self._executor.submit(fn, task)

    def addresses(self) -> list[str]:
        """The scheduler's and the workers' addresses."""
        info = self._client.scheduler_info()
        return [str(info.get("address", "")), *sorted(info.get("workers", {}))]

    def lost(self, exc: BaseException) -> bool:
        """Dask replaces dead workers itself; a KilledWorker only fails its task."""
        return False

    def renew(self) -> None:
        """Nothing to do: the nannies restart workers."""

    def close(self, cancel: bool) -> None:
        """Close the client, and the cluster when it is ours."""
        if cancel and hasattr(self, "_executor"):
            self._executor.shutdown(wait=False)
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()

    def _check_versions(self) -> None:
        mine = installed_versions()
        theirs: dict[str, dict[str, str]] = self._client.run(installed_versions)
        for worker, found in sorted(theirs.items()):
            if found != mine:
                raise EngineError(
                    f"worker {worker} runs commsnav {found['commsnav']} on Python {found['python']}; "
                    f"this client has {mine['commsnav']} on {mine['python']} "
                    "(install the same on every worker)"
                )


def installed_versions() -> dict[str, str]:
    """The commsnav version and Python version of this process (a worker must match)."""
    import platform

    try:
        version = metadata.version("commsnav")
    except metadata.PackageNotFoundError:
        version = "not installed"
    return {"commsnav": version, "python": ".".join(platform.python_version_tuple()[:2])}


def parse_local(text: str) -> int:
    """The worker count of ``local:N``.

    Raises:
        EngineError: not ``local:N`` with N >= 1.
    """
    kind, _, count = text.partition(":")
    if kind != "local" or not count.isdigit() or int(count) < 1:
        raise EngineError(f"--cluster {text}: expected local:N with N >= 1 workers, e.g. local:2")
    return int(count)


@dataclass
class _Pending(Generic[T]):
    task: T
    attempt: int


def run_tasks(
    engine: Engine,
    fn: Callable[[T], R],
    tasks: Iterable[T],
    on_result: Callable[[T, R], Iterable[T]],
    on_failure: Callable[[T, str], None],
) -> None:
    """Run every task, and the tasks their results add, until none is left.

    Args:
        engine: where to run.
        fn: the function a worker applies to a task (picklable, top level).
        tasks: the first tasks.
        on_result: called in the client with each task's result; returns new tasks, which
            run before the remaining first ones.
        on_failure: called when a task failed twice (its worker died, or its result could
            not come back), with the reason.

    A KeyboardInterrupt propagates once the results already back have been handed over.
    """
    queue: deque[_Pending[T]] = deque(_Pending(t, 1) for t in tasks)
    retries: deque[_Pending[T]] = deque()
    flying: dict[Future[R], _Pending[T]] = {}
    lost = False

    def submit(item: _Pending[T], back: deque[_Pending[T]]) -> bool:
        nonlocal lost
        try:
            flying[engine.submit(fn, item.task)] = item
        except Exception as exc:
            if not engine.lost(exc):
                raise
            lost = True  # the pool broke under us: put the task back, renew first
            back.appendleft(item)
            return False
        return True

    while queue or retries or flying:
        if lost and not flying:
            engine.renew()
            lost = False
        if not lost:
            if retries and not flying:
                submit(retries.popleft(), retries)  # alone: if it fails again, it was its own fault
            elif not retries and all(p.attempt == 1 for p in flying.values()):
                limit = IN_FLIGHT_PER_SLOT * engine.slots
                while queue and len(flying) < limit:
                    if not submit(queue.popleft(), queue):
                        break
        done, _ = wait(list(flying), return_when=FIRST_COMPLETED)
        for future in done:
            item = flying.pop(future)
            try:
                result = future.result()
            except Exception as exc:  # the worker died, or the result could not come back
                lost = lost or engine.lost(exc)
                if item.attempt == 1:
                    retries.append(_Pending(item.task, 2))
                else:
                    on_failure(item.task, _describe(exc))
                continue
            queue.extendleft(reversed([_Pending(t, 1) for t in on_result(item.task, result)]))


def _describe(exc: BaseException) -> str:
    name = type(exc).__name__
    if isinstance(exc, BrokenProcessPool) or name == "KilledWorker":
        return f"its worker died twice ({name}: {exc})"
    return f"{name}: {exc}"

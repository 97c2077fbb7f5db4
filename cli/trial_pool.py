"""Running simulate's trials, in this process or in worker processes, and stopping them cleanly.

With one worker the trials run here, one after the other. With more, each trial runs in its
own process (started by a fork server, so no thread of this process is forked), at most
``workers`` at a time, and sends run.json's content back through a pipe. On Ctrl-C or
SIGTERM (a :class:`KeyboardInterrupt` here, see :mod:`commsnav.cli.interrupts`) the trials
not started are cancelled, every running worker is sent SIGTERM, and their trials are
recorded as they stop (``interrupted``, with what they logged). A worker that dies without
an answer has its trial recorded as ``failed``.
"""

from __future__ import annotations

import json
import multiprocessing
import signal
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from pathlib import Path
from typing import Any

from commsnav.cli import interrupts
from commsnav.core.errors import CommsnavError
from commsnav.runlog import safewrite
from commsnav.runlog.files import read_json, to_jsonable
from commsnav.runlog.trials import TrialJob, failure, run_trial

STOP_WAIT = 30.0  # seconds a worker has to record its trial after SIGTERM
POLL = 0.5


@dataclass
class PoolResult:
    """What running the trials gave.

    Attributes:
        metas: run.json of every trial that ran (finished, interrupted or failed).
        interrupted: a signal stopped the run.
        not_started: jobs cancelled before they began.
    """

    metas: list[dict[str, Any]] = field(default_factory=list)
    interrupted: bool = False
    not_started: list[TrialJob] = field(default_factory=list)


def run_jobs(jobs: list[TrialJob], workers: int, on_start: Callable[[TrialJob], None],
             on_done: Callable[[dict[str, Any]], None]) -> PoolResult:
    """Run the trials (see the module docstring).

    Raises:
        CommsnavError: a trial's files cannot be written (e.g. a full disk).
    """
    if workers == 1:
        return _sequential(jobs, on_start, on_done)
    return _parallel(jobs, workers, on_start, on_done)


def _sequential(jobs: list[TrialJob], on_start: Callable[[TrialJob], None],
                on_done: Callable[[dict[str, Any]], None]) -> PoolResult:
    result = PoolResult()
    for i, job in enumerate(jobs):
        on_start(job)
        try:
            meta = run_trial(job)
        except KeyboardInterrupt:  # before the trial's log existed
            result.interrupted = True
            result.not_started = jobs[i:]
            return result
        result.metas.append(meta)
        on_done(meta)
        if interrupts.received() or meta["status"] == "interrupted":
            result.interrupted = True
            result.not_started = jobs[i + 1:]
            return result
    return result


def _worker(job: TrialJob, conn: Connection) -> None:
    interrupts.install_in_worker()
    try:
        answer: dict[str, Any] = {"meta": run_trial(job)}
    except KeyboardInterrupt:
        answer = {"error": {"type": "KeyboardInterrupt", "message": "interrupted before it began",
                            "exit_code": 130}}
    except BaseException as exc:  # reported by the parent, in run.json
        answer = {"error": failure(exc)}
    try:
        conn.send(answer)
    except (OSError, KeyboardInterrupt):
        pass
    finally:
        conn.close()


@dataclass
class _Running:
    job: TrialJob
    process: Any
    conn: Connection
    answer: dict[str, Any] | None = None


def _parallel(jobs: list[TrialJob], workers: int, on_start: Callable[[TrialJob], None],
              on_done: Callable[[dict[str, Any]], None]) -> PoolResult:
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["commsnav.cli.worker_boot", "commsnav.runlog.trials"])
    result = PoolResult()
    pending = list(jobs)
    running: list[_Running] = []
    try:
        _start_server(ctx)
        while pending or running:
            while pending and len(running) < workers:
                with _signals_held():  # a started worker is always in `running`, to be stopped
                    job = pending.pop(0)
                    reader, writer = ctx.Pipe(duplex=False)
                    process = ctx.Process(target=_worker, args=(job, writer), daemon=True,
                                          name=f"trial-{job.system}-{job.trial}")
                    process.start()
                    writer.close()
                    running.append(_Running(job, process, reader))
                on_start(job)
            wait([r.conn for r in running] + [r.process.sentinel for r in running], timeout=POLL)
            for r in [r for r in running if _collect(r)]:
                running.remove(r)
                meta = _meta_of(r)
                result.metas.append(meta)
                on_done(meta)
    except KeyboardInterrupt:
        result.interrupted = True
        result.not_started = pending
        for r in running:
            if r.process.is_alive():
                r.process.terminate()  # SIGTERM: the worker records its trial as interrupted
        deadline = time.monotonic() + STOP_WAIT
        while running:
            left = deadline - time.monotonic()
            if left <= 0:
                for r in running:
                    r.process.kill()
            wait([r.conn for r in running] + [r.process.sentinel for r in running],
                 timeout=max(min(left, POLL), 0.05))
            for r in [r for r in running if _collect(r) or left <= 0]:
                running.remove(r)
                r.process.join(1.0)
                result.metas.append(_meta_of(r))
    return result


@contextmanager
def _signals_held() -> Iterator[None]:
    """Within the block SIGINT and SIGTERM wait; they are delivered when it ends.

    Starting a worker and recording it are one step: a signal between the two would leave a
    worker that nobody stops (it would run its trial to the end).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, interrupts.SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def _start_server(ctx: Any) -> None:
    """Start the fork server (and resource tracker) with SIGINT ignored, and wait until it forks.

    A disposition of ``SIG_IGN`` survives ``exec``, and a Python that starts with SIGINT ignored
    keeps it so: a Ctrl-C to the process group while the server starts cannot kill it with a
    traceback. Signals to this process wait only while the server is spawned (an instant). A
    first process that does nothing then waits, interruptibly, until the server has imported
    its preload modules, so that starting a worker later is only a fork (short enough to hold
    signals across, see :func:`_signals_held`).
    """
    from multiprocessing import forkserver

    with _signals_held():
        main = threading.current_thread() is threading.main_thread()
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
        try:
            forkserver.ensure_running()
        finally:
            if main:
                signal.signal(signal.SIGINT, previous)
    ready = ctx.Process(target=_ready, daemon=True, name="forkserver-ready")
    ready.start()
    ready.join()


def _ready() -> None:
    """A worker that does nothing: its start shows the fork server is ready."""


def _collect(r: _Running) -> bool:
    """Read the worker's answer if there is one; True once the worker is done."""
    if r.answer is None:
        try:
            if r.conn.poll():
                r.answer = r.conn.recv()
        except (EOFError, OSError):
            r.answer = {}
    if r.answer is not None or not r.process.is_alive():
        r.process.join(5.0)
        r.conn.close()
        return True
    return False


def _meta_of(r: _Running) -> dict[str, Any]:
    """run.json of a worker's trial; a worker that died without one gets its trial failed."""
    answer = r.answer or {}
    if "meta" in answer:
        meta: dict[str, Any] = answer["meta"]
        return meta
    error = answer.get("error") or _death(r.process.exitcode)
    return record_failure(r.job, error)


def _death(exitcode: int | None) -> dict[str, Any]:
    """Why a worker that gave no answer ended: a signal (not a bug), or a crash (a bug)."""
    if exitcode is not None and exitcode < 0:
        name = signal.Signals(-exitcode).name if -exitcode in signal.valid_signals() else str(-exitcode)
        return {"type": "Signal", "message": f"the worker process was stopped by {name} before it answered",
                "exit_code": 128 - exitcode}
    return {"type": "WorkerDied", "message": f"the worker process exited with code {exitcode}",
            "exit_code": 1}


def record_failure(job: TrialJob, error: dict[str, Any]) -> dict[str, Any]:
    """Mark a trial whose process gave no answer as failed, in its run.json if it has one."""
    path = Path(job.directory) / "run.json"
    meta: dict[str, Any] = {"system": job.system, "trial": job.trial, "seed": job.seed}
    try:
        stored = read_json(path)
        if isinstance(stored, dict):
            meta = stored
    except CommsnavError:
        pass
    status = "interrupted" if int(error.get("exit_code", 1)) > 128 else "failed"
    meta.update(status=status, error=error)
    if path.parent.is_dir():
        try:
            safewrite.atomic_write(path, json.dumps(to_jsonable(meta), indent=2) + "\n")
        except CommsnavError:
            pass
    return meta

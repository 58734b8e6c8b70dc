"""The page's worker processes: a pool that replaces itself when a worker dies.

:class:`WorkerPool` is an :class:`~concurrent.futures.Executor` over a
:class:`~concurrent.futures.ProcessPoolExecutor` of spawned processes. When a
worker process stops (killed, crashed, out of memory), the standard pool is
broken for good; this one starts a new pool in its place and fails only the
jobs that were running with :class:`WorkerStoppedError`, whose message the page
shows in its status line. Every later job runs on the new pool.

Each worker ignores Ctrl-C (the server ends it) and ends itself as soon as the
process that started it is gone, so that no worker can outlive the server,
however the server ended.

Examples
--------
>>> pool = WorkerPool(workers=1)
>>> pool.submit(pow, 2, 10).result()
1024
>>> pool.shutdown()
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import signal
import threading
import time
from collections.abc import Callable
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

__all__ = ["STOPPED", "WATCH_SECONDS", "WorkerPool", "WorkerStoppedError"]

#: The message of a job whose worker process stopped.
STOPPED = (
    "scanvib: a worker process stopped (killed or crashed); it was restarted: run again "
    "(move a control or press the button)"
)
#: How often a worker checks that the server that started it still runs, s.
WATCH_SECONDS = 0.5


class WorkerStoppedError(RuntimeError):
    """The worker process of a job stopped before the job ended (the pool was replaced)."""

    def __init__(self, message: str = STOPPED) -> None:
        super().__init__(message)


def _watch(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(WATCH_SECONDS)
    os._exit(0)  # the server is gone: so is its worker


def _start_worker(parent: int) -> None:
    """A worker's first step: leave Ctrl-C to the server; end when the server is gone."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_watch, args=(parent,), name="scanvib-watch", daemon=True).start()


def _guarded(job: Callable[..., Any], args: tuple[Any, ...], kwargs: dict[str, Any]) -> Any:
    """``job(*args, **kwargs)`` in a worker; an error that cannot be pickled back is sent as a
    :class:`RuntimeError` with its type and message (else it would break the pool)."""
    try:
        return job(*args, **kwargs)
    except Exception as exc:
        try:
            pickle.loads(pickle.dumps(exc))
        except Exception:
            raise RuntimeError(f"{type(exc).__name__}: {exc}") from None
        raise


class WorkerPool(Executor):
    """``workers`` spawned worker processes, replaced when one of them dies (module docstring).

    Attributes
    ----------
    restarts : int
        How many times the pool was replaced.
    """

    def __init__(self, workers: int = 2) -> None:
        self.workers = workers
        self.restarts = 0
        self._lock = threading.Lock()
        self._closed = False
        self._pool = self._new()

    def _new(self) -> ProcessPoolExecutor:
        context = multiprocessing.get_context("spawn")
        return ProcessPoolExecutor(max_workers=self.workers, mp_context=context,
                                   initializer=_start_worker, initargs=(os.getpid(),))  # fmt: skip

    def _replace(self, broken: ProcessPoolExecutor) -> None:
        """Put a new pool in place of ``broken`` (once, however many jobs saw it break)."""
        with self._lock:
            if self._pool is not broken or self._closed:
                return
            self._pool = self._new()
            self.restarts += 1
        broken.shutdown(wait=False, cancel_futures=True)

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future:
        """Run ``fn(*args, **kwargs)`` in a worker; the future fails with
        :class:`WorkerStoppedError` if its worker stops first."""
        with self._lock:
            pool = self._pool
        outer: Future = Future()
        try:
            inner = pool.submit(_guarded, fn, args, kwargs)
        except BrokenProcessPool:
            self._replace(pool)
            outer.set_exception(WorkerStoppedError())
            return outer

        def done(future: Future) -> None:
            if future.cancelled():
                outer.cancel()
                outer.set_running_or_notify_cancel()
            elif isinstance(future.exception(), BrokenProcessPool):
                self._replace(pool)
                outer.set_exception(WorkerStoppedError())
            elif future.exception() is not None:
                outer.set_exception(future.exception())  # type: ignore[arg-type]
            else:
                outer.set_result(future.result())

        inner.add_done_callback(done)
        return outer

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Shut the current pool down (see :meth:`concurrent.futures.Executor.shutdown`)."""
        with self._lock:
            self._closed = True
            pool = self._pool
        pool.shutdown(wait=wait, cancel_futures=cancel_futures)

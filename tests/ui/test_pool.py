"""The page's worker pool: a dead worker is replaced, errors come back, no worker outlives
its server (issue 23, class 11)."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from concurrent.futures.process import BrokenProcessPool

import psutil
import pytest

from scanvib.errors import UNSTABLE, RunFailedError
from scanvib.ui.pool import STOPPED, WATCH_SECONDS, WorkerPool, WorkerStoppedError


class TwoArgumentError(Exception):
    """An error that cannot be made again from its pickle (as the run errors were)."""

    def __init__(self, message: str, code: int) -> None:
        super().__init__(message)
        self.code = code


def raise_two_argument_error() -> None:
    raise TwoArgumentError("a bug in a worker", 7)


def raise_run_failed() -> None:
    raise RunFailedError("the loop is unstable", time=0.25, reason=UNSTABLE)


def gone(pid: int, within: float) -> bool:
    """Whether process ``pid`` ended (or is a zombie) within ``within`` seconds."""
    end = time.monotonic() + within
    while time.monotonic() < end:
        try:
            if psutil.Process(pid).status() == psutil.STATUS_ZOMBIE:
                return True
        except psutil.NoSuchProcess:
            return True
        time.sleep(0.05)
    return False


@pytest.fixture
def pool():
    p = WorkerPool(workers=1)
    yield p
    p.shutdown(wait=True, cancel_futures=True)


def test_a_killed_idle_worker_is_replaced_and_said(pool: WorkerPool) -> None:
    pid = pool.submit(os.getpid).result(timeout=60)
    assert pid != os.getpid()
    os.kill(pid, signal.SIGKILL)
    assert gone(pid, 10)
    with pytest.raises(WorkerStoppedError) as caught:  # the job that found the pool broken
        pool.submit(os.getpid).result(timeout=60)
    assert str(caught.value) == STOPPED
    again = pool.submit(os.getpid).result(timeout=60)  # the next one runs, on a new worker
    assert again not in (pid, os.getpid()) and pool.restarts == 1


def test_a_worker_killed_during_a_job_fails_only_that_job(pool: WorkerPool) -> None:
    pid = pool.submit(os.getpid).result(timeout=60)
    job = pool.submit(time.sleep, 60)
    time.sleep(0.5)
    os.kill(pid, signal.SIGKILL)
    start = time.monotonic()
    with pytest.raises(WorkerStoppedError):
        job.result(timeout=30)
    assert time.monotonic() - start < 10  # not the 60 s the job would have taken
    assert pool.submit(pow, 3, 4).result(timeout=60) == 81 and pool.restarts == 1


def test_errors_come_back_and_the_pool_lives_on(pool: WorkerPool) -> None:
    with pytest.raises(RunFailedError) as caught:
        pool.submit(raise_run_failed).result(timeout=60)
    assert (caught.value.time, caught.value.reason, caught.value.exit_status) == (0.25, UNSTABLE, 3)
    with pytest.raises(RuntimeError, match=r"^TwoArgumentError: a bug in a worker$"):
        pool.submit(raise_two_argument_error).result(timeout=60)
    assert pool.submit(pow, 2, 5).result(timeout=60) == 32 and pool.restarts == 0


def test_the_standard_pool_breaks_where_this_one_does_not() -> None:
    """The defect this pool prevents, shown on the standard pool (a check of the test above)."""
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    with ProcessPoolExecutor(max_workers=1, mp_context=get_context("spawn")) as plain:
        with pytest.raises(BrokenProcessPool):
            plain.submit(raise_two_argument_error).result(timeout=60)
        with pytest.raises(BrokenProcessPool):
            plain.submit(pow, 2, 5)


SERVER = """
import os, sys
from scanvib.ui.pool import WorkerPool
pool = WorkerPool(workers=2)
pids = {pool.submit(os.getpid).result(timeout=60) for _ in range(8)}
print(" ".join(map(str, sorted(pids))), flush=True)
os._exit(0)  # gone without a word, as after SIGKILL: no shutdown, no cleanup
"""


def test_no_worker_outlives_the_process_that_started_it() -> None:
    proc = subprocess.Popen([sys.executable, "-c", SERVER], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)  # fmt: skip
    pids: list[int] = []
    try:
        pids = [int(p) for p in proc.stdout.readline().split()]  # type: ignore[union-attr]
        assert proc.wait(timeout=60) == 0 and pids
        for pid in pids:
            assert gone(pid, 10 * WATCH_SECONDS + 5), f"worker {pid} outlived its server"
    finally:
        for pid in pids:  # never leave one behind, whatever happened
            with contextlib.suppress(psutil.NoSuchProcess):
                psutil.Process(pid).kill()
        if proc.poll() is None:
            proc.kill()
        proc.wait()
        proc.stdout.close()  # type: ignore[union-attr]

"""Running sweep chunks on a ``dask.distributed`` cluster (optional extra).

Nothing here is imported unless ``--scheduler`` or ``--workers`` is given, so
the default single-machine path needs no Dask. Install with
``pip install 'scanvib[dask]'``.

Each chunk is one task, :func:`scanvib.tuning.chunk.compute_chunk` with the serial
kernel (the cluster supplies the parallelism: one task per worker thread).
At most ``2 ×`` the cluster's thread count of chunks are in flight, so memory
stays bounded for any sweep size, and chunks are handed back as they finish
so that the driver writes each one to disk at once.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterable, Iterator
from typing import Any

from scanvib.errors import ConfigError

EXTRA_HINT = "pip install 'scanvib[dask]'"


def _import_distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise ConfigError(
            f"--scheduler and --workers need dask.distributed: {EXTRA_HINT}"
        ) from None
    return distributed


@contextlib.contextmanager
def dask_client(
    scheduler: str | None = None, workers: int | None = None, timeout: float = 10.0
) -> Iterator[Any]:
    """A connected ``distributed.Client``, closed (with its cluster) on exit.

    Parameters
    ----------
    scheduler : str, optional
        Address of a running scheduler, e.g. ``tcp://10.0.0.5:8786``.
    workers : int, optional
        Start a local cluster of this many single-threaded worker processes
        on 127.0.0.1 instead.
    timeout : float
        Seconds to wait for the scheduler to answer.

    Raises
    ------
    ConfigError
        If Dask is missing, both or neither source is given, or the scheduler
        cannot be reached in time.
    """
    if (scheduler is None) == (workers is None):
        raise ConfigError("give exactly one of --scheduler ADDRESS and --workers N")
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers {workers} is out of range; allowed: >= 1")
    if timeout <= 0:
        raise ConfigError(f"--connect-timeout {timeout:g} is out of range; allowed: > 0")
    distributed = _import_distributed()
    cluster = None
    with contextlib.ExitStack() as stack:
        if workers is not None:
            cluster = distributed.LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=None,
                # no dashboard; its bare HTTP server on a free loopback port, not 8787
                scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                silence_logs=logging.ERROR,
            )
            stack.callback(cluster.close)
            address = cluster.scheduler_address
        else:
            address = scheduler
        try:
            client = distributed.Client(address, timeout=timeout, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise ConfigError(
                f"cannot reach the Dask scheduler at {address!r} within {timeout:g} s: {reason}"
            ) from None
        stack.callback(client.close)
        yield client


def _threads(client: Any) -> int:
    try:
        return max(1, sum(client.nthreads().values()))
    except Exception:  # pragma: no cover - an old or odd scheduler
        return 1


def dask_executor(client: Any, in_flight: int | None = None) -> Any:
    """A sweep executor that runs chunk tasks on ``client``'s cluster.

    Parameters
    ----------
    client : distributed.Client
        A connected client.
    in_flight : int, optional
        Most chunks submitted but not yet collected (default 2 × threads).

    Returns
    -------
    callable
        ``executor(tasks)`` → iterator of (chunk index, chunk result), in
        completion order.
    """
    distributed = _import_distributed()
    from scanvib.tuning.chunk import compute_chunk

    limit = in_flight or 2 * _threads(client)

    def executor(tasks: Iterable[tuple[int, Any, dict[str, list[Any]]]]) -> Iterator:
        source = iter(tasks)
        index: dict[Any, int] = {}
        pending = distributed.as_completed(loop=client.loop)
        base_future = None

        def submit() -> bool:
            nonlocal base_future
            try:
                k, base, columns = next(source)
            except StopIteration:
                return False
            if base_future is None:
                base_future = client.scatter(base, broadcast=True)
            future = client.submit(compute_chunk, base_future, columns, False, pure=False)
            index[future] = k
            pending.add(future)
            return True

        for _ in range(limit):
            if not submit():
                break
        try:
            for future in pending:
                result = future.result()
                yield index.pop(future), result
                future.release()
                submit()
        finally:
            for future in list(index):
                future.cancel()

    return executor

"""Serving the design page on this machine only: 127.0.0.1, never another interface.

The Bokeh server binds :data:`ADDRESS` and accepts websocket connections only
from a page it served itself (origins ``127.0.0.1:PORT`` and ``localhost:PORT``);
one websocket message is at most :data:`MAX_MESSAGE_BYTES` (an upload is also
checked against :data:`scanvib.ui.state.MAX_UPLOAD_BYTES`). :func:`serve` runs
until Ctrl-C and then stops cleanly.
"""

from __future__ import annotations

import contextlib
import errno
import multiprocessing
import signal
import socket
import webbrowser
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import panel as pn

from scanvib.errors import ParameterError, ScanvibError
from scanvib.ui import live
from scanvib.ui.app import DesignPage, make_page
from scanvib.ui.state import Choice, Rig, compose

__all__ = ["ADDRESS", "MAX_MESSAGE_BYTES", "TITLE", "check_port", "origins", "serve", "server",
           "stop_pool", "url", "warm_up", "worker_pool"]  # fmt: skip

#: The only interface the page is served on.
ADDRESS = "127.0.0.1"
#: Largest websocket message accepted, bytes.
MAX_MESSAGE_BYTES = 4 * 1024 * 1024
#: The browser tab's title.
TITLE = "scanvib design page"


def url(port: int) -> str:
    """The page's address.

    Examples
    --------
    >>> url(5006)
    'http://127.0.0.1:5006/'
    """
    return f"http://{ADDRESS}:{port}/"


def origins(port: int) -> list[str]:
    """The websocket origins allowed: pages served from this machine on ``port``.

    Examples
    --------
    >>> origins(5006)
    ['127.0.0.1:5006', 'localhost:5006']
    """
    return [f"{ADDRESS}:{port}", f"localhost:{port}"]


def check_port(port: int) -> None:
    """Refuse a port out of range or already in use on 127.0.0.1 (one-line message).

    Examples
    --------
    >>> check_port(70000)
    Traceback (most recent call last):
    ...
    scanvib.errors.ParameterError: port = 70000 is out of range; allowed: 1 to 65535
    """
    if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535:
        raise ParameterError(f"port = {port!r} is out of range; allowed: 1 to 65535")
    probe = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        probe.bind((ADDRESS, port))
    except OSError as exc:
        why = "in use" if exc.errno == errno.EADDRINUSE else (exc.strerror or str(exc))
        raise ParameterError(
            f"port = {port} cannot be served on {ADDRESS} ({why}); allowed: a free port"
        ) from None
    finally:
        probe.close()


def warm_up(rig: Rig) -> None:
    """Compute each kind's analysis once, so a session's first slider move is as fast as the
    next (the first rig analysis imports python-control, the first run compiles)."""
    for kind in ("paper", "rig"):
        with contextlib.suppress(ScanvibError):  # the page shows it
            live.live_analysis(compose(rig, Choice.of(rig.config)._replace(kind=kind)), cycle=None)


def _quiet() -> None:
    """A worker process leaves Ctrl-C to the server, which ends it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def worker_pool() -> ProcessPoolExecutor:
    """Two worker processes (spawned, Ctrl-C ignored): a page's runs and a comparison.

    Examples
    --------
    >>> pool = worker_pool()
    >>> pool.submit(url, 5006).result()
    'http://127.0.0.1:5006/'
    >>> pool.shutdown()
    """
    context = multiprocessing.get_context("spawn")
    return ProcessPoolExecutor(max_workers=2, mp_context=context, initializer=_quiet)


def stop_pool(pool: ProcessPoolExecutor) -> None:
    """End the worker processes now, with a run or a comparison in progress.

    For the process of ``scanvib ui`` (:func:`serve`), which starts no other children:
    the pool's processes are its active children.
    """
    pool.shutdown(wait=False, cancel_futures=True)
    children = multiprocessing.active_children()
    for process in children:
        process.terminate()
    for process in children:
        process.join(5.0)


def server(
    rig: Rig,
    port: int,
    *,
    threaded: bool = False,
    pages: list[DesignPage] | None = None,
    pool: ProcessPoolExecutor | None = None,
) -> Any:
    """A Bokeh server of the page over ``rig`` on 127.0.0.1:``port``, started.

    ``threaded``: run it in a thread (returns a thread with ``stop()``; for tests);
    else the caller runs ``server.io_loop.start()``. ``pages`` collects each session's page;
    ``pool`` runs their simulations (:func:`worker_pool`; None: in threads of this process).
    """
    made = pages if pages is not None else []
    warm_up(rig)

    def app() -> Any:
        page = make_page(rig, pool)
        made.append(page)
        return page.view

    return pn.serve(
        app, port=port, address=ADDRESS, websocket_origin=origins(port), show=False,
        start=threaded, threaded=threaded, title=TITLE, verbose=False,
        websocket_max_message_size=MAX_MESSAGE_BYTES,
    )  # fmt: skip


def serve(rig: Rig, port: int, *, browser: bool = True, say: Callable[[str], None] = print) -> None:
    """Serve the page until Ctrl-C, print its URL, open it in the browser if ``browser``.

    Raises
    ------
    ParameterError
        For a port out of range or in use (:func:`check_port`), before anything starts.
    """
    check_port(port)
    pages: list[DesignPage] = []
    pool = worker_pool()
    srv = server(rig, port, pages=pages, pool=pool)
    srv.start()
    say(f"scanvib ui: serving the design page at {url(port)} (Ctrl-C stops)")
    if browser:
        srv.io_loop.add_callback(webbrowser.open, url(port))
    try:
        srv.io_loop.start()
    except KeyboardInterrupt:
        pass
    finally:
        for page in pages:
            page.close()
        srv.stop()
        stop_pool(pool)
        say("scanvib ui: stopped")

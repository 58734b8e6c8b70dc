"""Serving the design page on this machine only: 127.0.0.1, never another interface.

The Bokeh server binds :data:`ADDRESS`. Every request must name a loopback
host with the page's port in its ``Host`` header (:func:`hosts`; a page
reached through another name, as a DNS-rebinding page would, is refused), and
a websocket must come from a page served here (``Origin`` one of
:func:`origins`; a connection without an ``Origin`` is refused too) and carry
the session token the page was given: anything else is answered 403 before it
reaches the page or Bokeh (:func:`refusal`, :func:`guard`). One
websocket message is at most :data:`MAX_MESSAGE_BYTES` (an upload is also
checked against :data:`scanvib.ui.state.MAX_UPLOAD_BYTES`).

:func:`serve` runs until Ctrl-C (SIGINT), SIGTERM (``kill``, a service manager)
or SIGHUP (the terminal closed); each stops the server and every worker
process the same way, prints ``scanvib ui: stopped`` and ``scanvib ui`` exits 0.
"""

from __future__ import annotations

import contextlib
import errno
import multiprocessing
import signal
import socket
import time
import webbrowser
from collections.abc import Callable, Iterator, Mapping
from typing import Any
from urllib.parse import urlsplit

import panel as pn
from bokeh.util.token import check_token_signature, get_token_payload
from panel.io.threads import StoppableThread
from tornado.ioloop import IOLoop
from tornado.routing import Matcher, Rule
from tornado.web import Application, HTTPError, RequestHandler

from scanvib.errors import ParameterError, ScanvibError
from scanvib.ui import live
from scanvib.ui.app import DesignPage, make_page
from scanvib.ui.pool import WorkerPool
from scanvib.ui.state import Choice, Rig, compose

__all__ = ["ADDRESS", "MAX_MESSAGE_BYTES", "STOP_SIGNALS", "TITLE", "check_port", "guard",
           "hosts", "origins", "refusal", "serve", "server", "stop_pool", "url", "warm_up",
           "worker_pool"]  # fmt: skip

#: The only interface the page is served on.
ADDRESS = "127.0.0.1"
#: Largest websocket message accepted, bytes.
MAX_MESSAGE_BYTES = 4 * 1024 * 1024
#: The browser tab's title.
TITLE = "scanvib design page"
#: The signals that stop :func:`serve` (as Ctrl-C does).
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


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


def hosts(port: int) -> list[str]:
    """The ``Host`` headers allowed: a loopback name with the page's port.

    Examples
    --------
    >>> hosts(5006)
    ['127.0.0.1:5006', 'localhost:5006', '[::1]:5006']
    """
    return [*origins(port), f"[::1]:{port}"]


def _websocket(path: str, headers: Mapping[str, str]) -> bool:
    upgrade = (headers.get("Upgrade") or "").strip().lower() == "websocket"
    return upgrade or path.rstrip("/").endswith("/ws")


def refusal(port: int, path: str, headers: Mapping[str, str]) -> str | None:
    """Why a request for ``path`` with ``headers`` is refused (None: it is served).

    Examples
    --------
    >>> refusal(5006, "/", {"Host": "127.0.0.1:5006"}) is None
    True
    >>> refusal(5006, "/", {"Host": "evil.example:5006"})
    "Host 'evil.example:5006' is not this machine's page; allowed: 127.0.0.1:5006, ..."
    >>> refusal(5006, "/ws", {"Host": "localhost:5006", "Upgrade": "websocket"})
    'a websocket without an Origin; allowed: a page served from 127.0.0.1:5006 or localhost:5006'
    """
    host = (headers.get("Host") or "").strip().lower()
    if host not in hosts(port):
        allowed = ", ".join(hosts(port))
        return f"Host {host[:80]!r} is not this machine's page; allowed: {allowed}"
    if _websocket(path, headers):
        origin = headers.get("Origin")
        mine = " or ".join(origins(port))
        if origin is None:
            return f"a websocket without an Origin; allowed: a page served from {mine}"
        parts = urlsplit(origin.strip().lower())
        if parts.scheme not in ("http", "https") or parts.netloc not in origins(port):
            return f"a websocket from Origin {origin[:80]!r}; allowed: a page served from {mine}"
    return None


def _token_ok(app: Any, protocol: str) -> bool:
    """Whether a websocket's ``Sec-WebSocket-Protocol`` is ``bokeh, <token>`` with a token Bokeh
    accepts (else Bokeh's handler raises, with a traceback in the terminal)."""
    parts = [p.strip() for p in protocol.split(",")]
    if len(parts) != 2 or parts[0] != "bokeh" or not parts[1]:
        return False
    try:
        signed = check_token_signature(parts[1], signed=app.sign_sessions,
                                       secret_key=app.secret_key)  # fmt: skip
        expiry = get_token_payload(parts[1]).get("session_expiry")
    except Exception:  # a token that is not one
        return False
    return bool(signed) and isinstance(expiry, int | float) and time.time() < expiry


class _Refused(Matcher):
    """Matches the requests refused (:func:`refusal`, or a websocket without a valid Bokeh
    token), so that the 403 handler takes them before any of Bokeh's."""

    def __init__(self, port: int, app: Any) -> None:
        self.port, self.app = port, app

    def match(self, request: Any) -> dict[str, Any] | None:
        headers = request.headers
        if refusal(self.port, request.path, headers) is not None:
            return {}
        if _websocket(request.path, headers) and not _token_ok(
            self.app, headers.get("Sec-WebSocket-Protocol") or ""
        ):
            return {}
        return None


class _Forbidden(RequestHandler):
    """Answers 403 to any method."""

    def prepare(self) -> None:
        raise HTTPError(403)


def guard(bokeh_server: Any, port: int) -> None:
    """Put the :func:`refusal` check in front of every route of ``bokeh_server``.

    Raises
    ------
    RuntimeError
        If the server's Tornado application cannot be found (a Bokeh change): the page is
        not served unguarded.
    """
    app = getattr(bokeh_server, "_tornado", None)  # Bokeh keeps its application here
    if not isinstance(app, Application):
        raise RuntimeError("the Bokeh server's Tornado application was not found")
    router = app.default_router
    router.rules.insert(0, router.process_rule(Rule(_Refused(port, app), _Forbidden)))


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


def worker_pool() -> WorkerPool:
    """Two worker processes (spawned, Ctrl-C ignored, replaced when one dies): a page's runs
    and a comparison (:class:`scanvib.ui.pool.WorkerPool`).

    Examples
    --------
    >>> pool = worker_pool()
    >>> pool.submit(url, 5006).result()
    'http://127.0.0.1:5006/'
    >>> pool.shutdown()
    """
    return WorkerPool(workers=2)


def stop_pool(pool: WorkerPool) -> None:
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
        if process.is_alive():
            process.kill()
            process.join(5.0)


def _bokeh_server(app: Callable[[], Any], port: int, loop: IOLoop | None = None) -> Any:
    """The Bokeh server of ``app`` on 127.0.0.1:``port``, guarded (:func:`guard`), not started."""
    srv = pn.serve(
        app, port=port, address=ADDRESS, websocket_origin=origins(port), show=False,
        start=False, title=TITLE, verbose=False, websocket_max_message_size=MAX_MESSAGE_BYTES,
        **({} if loop is None else {"loop": loop}),
    )  # fmt: skip
    guard(srv, port)
    return srv


def server(
    rig: Rig,
    port: int,
    *,
    threaded: bool = False,
    pages: list[DesignPage] | None = None,
    pool: WorkerPool | None = None,
) -> Any:
    """A Bokeh server of the page over ``rig`` on 127.0.0.1:``port``, guarded (:func:`guard`).

    ``threaded``: run it in a thread, started (returns a thread with ``stop()``; for tests);
    else the caller starts it and runs ``server.io_loop.start()``. ``pages`` collects each
    session's page; ``pool`` runs their simulations (:func:`worker_pool`; None: in threads
    of this process).
    """
    made = pages if pages is not None else []
    warm_up(rig)

    def app() -> Any:
        page = make_page(rig, pool)
        made.append(page)
        return page.view

    if not threaded:
        return _bokeh_server(app, port)
    loop = IOLoop(make_current=False)

    def run() -> Any:
        srv = _bokeh_server(app, port, loop)
        srv.start()
        srv.io_loop.start()  # until the thread's stop()
        return srv

    thread = StoppableThread(target=run, io_loop=loop, owns_loop=True, daemon=True)
    thread.start()
    return thread


@contextlib.contextmanager
def _stop_on_signals() -> Iterator[None]:
    """SIGTERM and SIGHUP stop like Ctrl-C (a KeyboardInterrupt where the program is)."""

    def interrupt(_signum: int, _frame: Any) -> None:
        raise KeyboardInterrupt

    before = {sig: signal.signal(sig, interrupt) for sig in STOP_SIGNALS}
    try:
        yield
    finally:
        for sig, handler in before.items():
            signal.signal(sig, handler)


@contextlib.contextmanager
def _no_signals() -> Iterator[None]:
    """Cleaning up: a second Ctrl-C, SIGTERM or SIGHUP cannot cut it short (it is bounded)."""
    before = {sig: signal.signal(sig, signal.SIG_IGN) for sig in STOP_SIGNALS}
    try:
        yield
    finally:
        for sig, handler in before.items():
            signal.signal(sig, handler)


def serve(rig: Rig, port: int, *, browser: bool = True, say: Callable[[str], None] = print) -> None:
    """Serve the page until Ctrl-C, SIGTERM or SIGHUP, print its URL, open it in the browser if
    ``browser``; then stop the server and every worker process (none outlives it).

    Raises
    ------
    ParameterError
        For a port out of range or in use (:func:`check_port`), before anything starts.
    """
    check_port(port)
    pages: list[DesignPage] = []
    pool: WorkerPool | None = None
    srv: Any = None
    try:
        with _stop_on_signals():
            pool = worker_pool()
            srv = server(rig, port, pages=pages, pool=pool)
            srv.start()
            say(f"scanvib ui: serving the design page at {url(port)} (Ctrl-C stops)")
            if browser:
                srv.io_loop.add_callback(webbrowser.open, url(port))
            srv.io_loop.start()
    except KeyboardInterrupt:
        pass
    finally:
        with _no_signals():
            for page in pages:
                page.close()
            if srv is not None:
                srv.stop()
            if pool is not None:
                stop_pool(pool)
            with contextlib.suppress(OSError):  # SIGHUP: the terminal may be gone
                say("scanvib ui: stopped")

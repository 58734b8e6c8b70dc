"""``scanvib ui``: 127.0.0.1 only, the URL printed, one-line errors, Ctrl-C stops cleanly."""

from __future__ import annotations

import base64
import contextlib
import dataclasses
import importlib.util
import logging
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import psutil
import pytest

from scanvib.cli import main

pytest.importorskip("panel")

from scanvib.ui.server import ADDRESS, check_port, origins, url

SCANVIB = [sys.executable, "-m", "scanvib"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind((ADDRESS, 0))
        return int(s.getsockname()[1])


def listening(port: int) -> list[str]:
    """Local addresses listening on ``port`` (hex IPv4 of /proc/net/tcp, state 0A)."""
    rows = Path("/proc/net/tcp").read_text().splitlines()[1:]
    found = []
    for row in rows:
        local, state = row.split()[1], row.split()[3]
        host, hex_port = local.split(":")
        if int(hex_port, 16) == port and state == "0A":
            found.append(socket.inet_ntoa(bytes.fromhex(host)[::-1]))
    return found


@pytest.mark.parametrize("port", ["0", "70000", "-1"])
def test_port_out_of_range_is_one_line_exit_2(port: str, capsys) -> None:
    assert main(["ui", "--no-browser", "--port", port]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("scanvib: error: port = ")
    assert "allowed: 1 to 65535" in err


def test_busy_port_is_one_line_exit_2(capsys) -> None:
    with socket.socket() as s:
        s.bind((ADDRESS, 0))
        s.listen()
        port = s.getsockname()[1]
        assert main(["ui", "--no-browser", "--port", str(port)]) == 2
    err = capsys.readouterr().err
    assert err == f"scanvib: error: port = {port} cannot be served on 127.0.0.1 (in use); " \
        "allowed: a free port\n"  # fmt: skip


def test_without_panel_the_error_names_the_extra(monkeypatch, capsys) -> None:
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "panel" else real(name, *a))  # fmt: skip
    assert main(["ui", "--no-browser"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pip install 'scanvib[ui]'" in err


def test_origins_and_url_are_local() -> None:
    assert origins(5006) == ["127.0.0.1:5006", "localhost:5006"]
    assert url(5006) == "http://127.0.0.1:5006/"
    with pytest.raises(ValueError, match="out of range"):
        check_port(True)  # type: ignore[arg-type]


# --- the server as a process: every stop signal ends it and every worker (issue 23, class 11) ---


class Served:
    """``scanvib ui --no-browser --port P`` in its own session, with one page open (so its
    worker processes run); :meth:`stop` sends a signal and returns (status, stdout, stderr)."""

    def __init__(self) -> None:
        self.port = free_port()
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        self.proc = subprocess.Popen(
            [*SCANVIB, "ui", "--no-browser", "--port", str(self.port)], env=env,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
        )  # fmt: skip
        self.children: list[psutil.Process] = []

    def open_page(self) -> str:
        """Wait for the URL line, load the page, wait for its worker processes; the line."""
        line = self.proc.stdout.readline()  # type: ignore[union-attr]
        with urllib.request.urlopen(url(self.port), timeout=60) as page:  # a session starts runs
            assert page.status == 200 and b"bokeh" in page.read().lower()
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # the resource tracker and at least one worker
            self.children = psutil.Process(self.proc.pid).children(recursive=True)
            if len(self.children) >= 2:
                break
            time.sleep(0.1)
        assert len(self.children) >= 2, "no worker process started"
        return line

    def stop(self, sig: int) -> tuple[int, str, str]:
        self.proc.send_signal(sig)
        out, err = self.proc.communicate(timeout=60)
        return self.proc.returncode, out, err

    def survivors(self, within: float = 10.0) -> list[int]:
        """The children still running ``within`` s after the server ended."""
        _, alive = psutil.wait_procs(self.children, timeout=within)
        running = []
        for process in alive:
            with contextlib.suppress(psutil.NoSuchProcess):
                if process.status() != psutil.STATUS_ZOMBIE:
                    running.append(process.pid)
        return running

    def clean_up(self) -> None:
        """Leave nothing behind, whatever the test found: the server, its children, its group."""
        for process in self.children:
            with contextlib.suppress(psutil.NoSuchProcess):
                process.kill()
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate()
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.proc.pid, signal.SIGKILL)  # its group: anything else it started


def test_serves_on_loopback_only_and_every_stop_signal_ends_it_and_its_workers() -> None:
    """Ctrl-C, ``kill`` (SIGTERM, as a service manager stops it) and a closed terminal (SIGHUP)
    each stop the server and every worker process, exit 0; three servers at once, to keep the
    suite short."""
    signals = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
    servers = {sig: Served() for sig in signals}
    try:
        lines = {sig: served.open_page() for sig, served in servers.items()}
        for served in servers.values():
            assert listening(served.port) == ["127.0.0.1"]
        outcomes = {sig: served.stop(sig) for sig, served in servers.items()}
        left = {sig: served.survivors() for sig, served in servers.items()}
    finally:
        for served in servers.values():
            served.clean_up()
    for sig, (status, out, err) in outcomes.items():
        port = servers[sig].port
        assert lines[sig].startswith(f"scanvib ui: serving the design page at {url(port)}")
        assert status == 0, (sig, err)
        assert "Traceback" not in err and out.rstrip().endswith("scanvib ui: stopped"), sig
        assert left[sig] == [], f"{sig!r} left worker processes running"


# --- the Host and Origin guard (loopback requests only) ---------------------------------------


@pytest.fixture(scope="module")
def guarded_port():
    from scanvib.config.sources import apply
    from scanvib.ui.server import server
    from scanvib.ui.state import rig_from_preset

    rig = rig_from_preset("mems")
    short = dataclasses.replace(rig, config=apply(rig.config, {"simulation": {"duration": 1.5}}))
    port = free_port()
    # the test's own websockets close at once: Bokeh's warnings about that are not the test's
    quiet = [logging.getLogger(n) for n in ("bokeh.server.views.ws", "panel.io.document")]
    levels = [logger.level for logger in quiet]
    for logger in quiet:
        logger.setLevel(logging.ERROR)
    thread = server(short, port, threaded=True)
    deadline = time.monotonic() + 60
    while not listening(port) and time.monotonic() < deadline:
        time.sleep(0.1)
    yield port
    thread.stop()
    thread.join(30)
    for logger, level in zip(quiet, levels, strict=True):
        logger.setLevel(level)


def raw_status(port: int, lines: list[str]) -> int:
    """The status code of a raw HTTP request (``lines`` without the blank line) to 127.0.0.1."""
    with socket.create_connection((ADDRESS, port), timeout=30) as conn:
        conn.sendall(("\r\n".join(lines) + "\r\n\r\n").encode("latin-1"))
        head = conn.recv(4096).decode("latin-1")
    return int(head.split()[1])


def get(port: int, path: str, host: str | None) -> int:
    """GET ``path`` with ``Host: host`` (None: no Host header, as HTTP/1.0 allows)."""
    if host is None:
        return raw_status(port, [f"GET {path} HTTP/1.0"])
    return raw_status(port, [f"GET {path} HTTP/1.1", f"Host: {host}"])


def websocket(port: int, **headers: str) -> int:
    key = base64.b64encode(os.urandom(16)).decode()
    lines = ["GET /ws HTTP/1.1", f"Host: 127.0.0.1:{port}", "Connection: Upgrade",
             "Upgrade: websocket", "Sec-WebSocket-Version: 13",
             f"Sec-WebSocket-Key: {key}"]  # fmt: skip
    return raw_status(port, lines + [f"{k.replace('_', '-')}: {v}" for k, v in headers.items()])


def test_loopback_hosts_are_served(guarded_port: int) -> None:
    p = guarded_port
    for host in (f"127.0.0.1:{p}", f"localhost:{p}", f"LOCALHOST:{p}", f"[::1]:{p}"):
        assert get(p, "/favicon.ico", host) == 200, host


@pytest.mark.parametrize("host", ["evil.example:{p}", "127.0.0.1:{q}", "127.0.0.1", "localhost",
                                  "localhost.evil.example:{p}", "10.0.0.1:{p}", "127.0.0.1:{p}.x",
                                  None])  # fmt: skip
def test_any_other_host_is_refused_403(guarded_port: int, host: str | None, caplog) -> None:
    p = guarded_port
    name = None if host is None else host.format(p=p, q=p + 1)
    for path in ("/", "/favicon.ico", "/static/js/bokeh.min.js"):
        assert get(p, path, name) == 403, (path, name)
    assert not [r for r in caplog.records if r.exc_info], "a refusal logged a traceback"


def test_websockets_need_the_pages_origin_and_token(guarded_port: int, caplog) -> None:
    from bokeh.util.token import generate_jwt_token, generate_session_id

    p = guarded_port
    page = f"http://127.0.0.1:{p}"
    token = generate_jwt_token(generate_session_id())  # as the page's script is given one
    good = f"bokeh, {token}"
    assert websocket(p) == 403  # no Origin: a script, not a page
    assert websocket(p, Sec_WebSocket_Protocol=good) == 403
    for origin in ("http://evil.example", f"http://evil.example:{p}", "null",
                   f"http://127.0.0.1:{p + 1}", f"file://127.0.0.1:{p}"):  # fmt: skip
        assert websocket(p, Origin=origin, Sec_WebSocket_Protocol=good) == 403, origin
    for protocol in (None, "bokeh", "bokeh, not-a-token", "chat, " + token):
        extra = {} if protocol is None else {"Sec_WebSocket_Protocol": protocol}
        assert websocket(p, Origin=page, **extra) == 403, protocol  # Bokeh would raise
    assert not [r for r in caplog.records if r.exc_info], "a refusal logged a traceback"
    assert websocket(p, Origin=page, Sec_WebSocket_Protocol=good) == 101  # the page's own
    assert websocket(p, Origin=f"http://localhost:{p}", Sec_WebSocket_Protocol=good) == 101

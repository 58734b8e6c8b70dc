"""``scanvib ui``: 127.0.0.1 only, the URL printed, one-line errors, Ctrl-C stops cleanly."""

from __future__ import annotations

import importlib.util
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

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


def test_serves_on_loopback_only_and_ctrl_c_exits_0() -> None:
    port = free_port()
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([*SCANVIB, "ui", "--no-browser", "--port", str(port)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        line = proc.stdout.readline()  # type: ignore[union-attr]
        assert line.strip().startswith(f"scanvib ui: serving the design page at {url(port)}")
        assert listening(port) == ["127.0.0.1"]
        with urllib.request.urlopen(url(port), timeout=60) as page:  # a session starts runs
            assert page.status == 200 and b"bokeh" in page.read().lower()
        time.sleep(1.0)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert "Traceback" not in err and "stopped" in out

"""file_digest: the SHA-256 of a large input, read in blocks through the gateway's checks."""

from __future__ import annotations

import hashlib
import os
import signal
from pathlib import Path
from typing import Any

import pytest

from scanvib.errors import OutputError
from scanvib.gateway import reading
from scanvib.gateway.reading import file_digest


def test_the_digest_and_size_are_those_of_the_bytes(tmp_path: Path) -> None:
    data = os.urandom(3 * (1 << 20) + 17)  # more than one block
    path = tmp_path / "t.csv"
    path.write_bytes(data)
    assert file_digest(path, what="t", max_bytes=len(data)) == (
        hashlib.sha256(data).hexdigest(),
        len(data),
    )


def test_a_file_over_the_limit_is_refused_before_it_is_read(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "t.csv"
    path.write_bytes(b"x" * 100)
    reads: list[Any] = []
    monkeypatch.setattr(reading.os, "read", lambda *a: reads.append(a) or b"")
    with pytest.raises(OutputError, match=r"^table 't' is larger than 99 bytes \(100\)"):
        file_digest(path, what="table 't'", max_bytes=99, error=OutputError)
    assert reads == []


@pytest.mark.parametrize("kind", ["folder", "fifo", "missing"])
def test_what_is_not_a_regular_file_is_refused_without_blocking(tmp_path: Path, kind: str) -> None:
    path = tmp_path / "t.csv"
    if kind == "folder":
        path.mkdir()
    elif kind == "fifo":
        os.mkfifo(path)

    def hang(signum: int, frame: Any) -> None:
        raise TimeoutError("file_digest blocked")

    previous = signal.signal(signal.SIGALRM, hang)
    signal.setitimer(signal.ITIMER_REAL, 5.0)
    try:
        with pytest.raises(OutputError) as caught:
            file_digest(path, what="table 't'", max_bytes=1 << 20, error=OutputError)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    said = {"folder": "is a folder", "fifo": "is a FIFO", "missing": "cannot be read"}[kind]
    assert str(caught.value).startswith(f"table 't' {said}")


def test_every_file_digested_is_reported_to_the_read_hooks(tmp_path: Path) -> None:
    path = tmp_path / "t.csv"
    path.write_bytes(b"abc")
    seen: list[tuple[str, str]] = []
    hook = reading.on_read(lambda p, what: seen.append((p, what)))
    try:
        file_digest(path, what="table 't'", max_bytes=3)
    finally:
        reading._READ_HOOKS.remove(hook)
    assert seen == [(str(path), "table 't'")]

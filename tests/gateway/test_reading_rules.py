"""The one way in at its edges: what mutation testing of the gateway left alive (issue 23).

Each test pins one rule of :mod:`scanvib.gateway.reading` that no other test
held: the descriptor is opened non-blocking and close-on-exec, the read hook gets
the path and the name, a file larger than one read is returned whole, the exact
size limit, a read error and a file that grows while it is read, the default
names and offers of ``read_toml``/``read_json``, and the caller's error type at
every step.
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import stat
from collections.abc import Callable
from pathlib import Path

import pytest

from scanvib.errors import ConfigError, ParameterError
from scanvib.gateway.reading import (
    decode_text,
    file_digest,
    file_kind,
    on_read,
    parse_json,
    parse_toml,
    read_bytes,
    read_json,
    read_text,
    read_toml,
)

#: What the hook below saw: (path, what, O_NONBLOCK set, FD_CLOEXEC set) per opened file.
seen: list[tuple[str, str, bool, bool]] = []
armed: list[bool] = []


def _flags_of(path: str) -> tuple[bool, bool]:
    """The status and descriptor flags of this process's open descriptor on ``path``."""
    target = os.path.realpath(path)
    for name in os.listdir("/proc/self/fd"):
        try:
            if os.readlink(f"/proc/self/fd/{name}") == target:
                fd = int(name)
                nonblock = bool(fcntl.fcntl(fd, fcntl.F_GETFL) & os.O_NONBLOCK)
                cloexec = bool(fcntl.fcntl(fd, fcntl.F_GETFD) & fcntl.FD_CLOEXEC)
                return nonblock, cloexec
        except OSError:
            continue
    raise AssertionError(f"no open descriptor on {path}")


def _hook(path: str, what: str) -> None:
    # Registered for the rest of the test process (hooks cannot be removed through the
    # public API); it does nothing unless a test below arms it.
    if armed:
        seen.append((path, what, *_flags_of(path)))


def digest_of(path: str | Path, *, what: str, max_bytes: int, **kwargs: object) -> tuple[str, int]:
    """:func:`file_digest` under the name of the reader it mirrors."""
    return file_digest(path, what=what, max_bytes=max_bytes, **kwargs)  # type: ignore[arg-type]


def expected(reader: object, data: bytes) -> object:
    """What ``reader`` returns for a file holding ``data``, computed here."""
    return data if reader is read_bytes else (hashlib.sha256(data).hexdigest(), len(data))


READERS = pytest.mark.parametrize("reader", [read_bytes, digest_of], ids=["bytes", "digest"])


@READERS
def test_the_file_is_opened_non_blocking_and_close_on_exec(
    reader: Callable[..., object], tmp_path: Path
) -> None:
    assert on_read(_hook) is _hook
    assert on_read(_hook) is _hook  # once: a second registration does nothing
    path = tmp_path / "a.txt"
    path.write_bytes(b"data")
    seen.clear()
    armed.append(True)
    try:
        assert reader(path, what="the file", max_bytes=10) == expected(reader, b"data")
        assert reader(str(path), what="again", max_bytes=10) == expected(reader, b"data")
    finally:
        armed.clear()
    assert seen == [(str(path), "the file", True, True), (str(path), "again", True, True)]


@READERS
def test_a_file_larger_than_one_read_comes_back_whole(
    reader: Callable[..., object], tmp_path: Path
) -> None:
    data = os.urandom(1 << 20) + b"middle" + os.urandom((1 << 20) + 7)  # three reads of 1 MiB
    path = tmp_path / "big.bin"
    path.write_bytes(data)
    assert reader(path, what="big", max_bytes=len(data)) == expected(reader, data)
    with pytest.raises(ConfigError) as caught:
        reader(path, what="big", max_bytes=len(data) - 1)
    n = len(data)
    assert str(caught.value) == (
        f"big is larger than {n - 1} bytes ({n}); allowed: at most {n - 1} bytes"
    )


@READERS
def test_a_read_error_and_a_growing_file_are_one_line(
    reader: Callable[..., object], tmp_path: Path
) -> None:
    def refusal(path: str | Path, **kwargs: object) -> str:
        with pytest.raises(ConfigError) as caught:
            reader(path, what="it", max_bytes=100, **kwargs)
        return str(caught.value)

    # /proc/self/mem is a regular file whose first page cannot be read (EIO).
    assert refusal("/proc/self/mem") == "it cannot be read: Input/output error"
    # /proc files report a size of 0 and then hold more: a file that grows while read.
    assert os.stat("/proc/self/status").st_size == 0
    assert refusal("/proc/self/status") == (
        "it grew while it was read; allowed: a file that is not being written"
    )
    assert refusal(tmp_path / "none") == "it cannot be read: No such file or directory"
    assert refusal("a\x00b") == "it cannot be read: the name holds a NUL byte"
    assert refusal(tmp_path) == "it is a folder; allowed: a regular file"
    assert refusal(tmp_path, allowed="a log") == "it is a folder; allowed: a log"
    with pytest.raises(ParameterError):
        reader(tmp_path, what="it", max_bytes=100, error=ParameterError)
    with pytest.raises(ParameterError):
        reader("/proc/self/status", what="it", max_bytes=100, error=ParameterError)


def test_every_kind_of_special_file_is_named() -> None:
    assert file_kind(stat.S_IFREG | 0o644) is None
    assert file_kind(stat.S_IFDIR | 0o755) == "a folder"
    assert file_kind(stat.S_IFIFO | 0o644) == "a FIFO (named pipe)"
    assert file_kind(stat.S_IFSOCK | 0o644) == "a socket"
    assert file_kind(stat.S_IFCHR | 0o644) == "a character device"
    assert file_kind(stat.S_IFBLK | 0o644) == "a block device"
    assert file_kind(stat.S_IFLNK | 0o777) == "not a regular file"  # none of those


def test_default_names_and_offers(tmp_path: Path) -> None:
    def refusal(call: object, *args: object, **kwargs: object) -> str:
        with pytest.raises(ConfigError) as caught:
            call(*args, **kwargs)  # type: ignore[operator]
        return str(caught.value)

    assert refusal(read_text, tmp_path, what="the input", max_bytes=10) == (
        "the input is a folder; allowed: a regular file"
    )
    assert (
        refusal(read_toml, tmp_path) == f"file {str(tmp_path)!r} is a folder; allowed: a TOML file"
    )
    assert (
        refusal(read_json, tmp_path) == f"file {str(tmp_path)!r} is a folder; allowed: a JSON file"
    )
    assert refusal(read_json, str(tmp_path) + "/") == (
        f"file {str(tmp_path)!r} is a folder; allowed: a JSON file"  # named as a Path
    )
    assert refusal(read_toml, tmp_path, what="config 'c'") == (
        "config 'c' is a folder; allowed: a TOML file"
    )


def test_too_deep_is_refused_by_the_parser_too() -> None:
    def refusal(call: object, text: str) -> str:
        with pytest.raises(ConfigError) as caught:
            call(text, what="the input")  # type: ignore[operator]
        return str(caught.value)

    deep = "the input nests values more than 32 deep; allowed: at most 32 levels"
    assert refusal(parse_toml, "v = " + "[" * 3000 + "]" * 3000) == deep  # RecursionError
    assert refusal(parse_json, "[" * 100_000 + "]" * 100_000) == deep


def test_the_callers_error_type_is_raised_at_every_step(tmp_path: Path) -> None:
    folder = tmp_path
    bad_utf8 = tmp_path / "bad.txt"
    bad_utf8.write_bytes(b"a = '\xff'\n")
    bad_toml = tmp_path / "bad.toml"
    bad_toml.write_text("a = = 1\n", encoding="utf-8")
    bad_json = tmp_path / "bad.json"
    bad_json.write_text("{1:", encoding="utf-8")
    deep_toml = tmp_path / "deep.toml"
    deep_toml.write_text("v = " + "[" * 40 + "]" * 40 + "\n", encoding="utf-8")
    deep_json = tmp_path / "deep.json"
    deep_json.write_text("[" * 40 + "]" * 40, encoding="utf-8")
    calls = [
        (read_text, folder, {"what": "x", "max_bytes": 10}),
        (read_text, bad_utf8, {"what": "x", "max_bytes": 100}),
        (read_toml, folder, {}),
        (read_toml, bad_toml, {}),
        (read_toml, deep_toml, {}),
        (read_json, folder, {}),
        (read_json, bad_json, {}),
        (read_json, deep_json, {}),
    ]
    for call, path, kwargs in calls:
        with pytest.raises(ParameterError):  # not the default ConfigError
            call(path, error=ParameterError, **kwargs)
    for parse, text in (
        (parse_toml, "v = " + "[" * 40 + "]" * 40),
        (parse_json, "[" * 40 + "]" * 40),
    ):
        with pytest.raises(ParameterError):
            parse(text, what="x", error=ParameterError)
    with pytest.raises(ParameterError):
        decode_text(b"\xff", what="x", error=ParameterError)


def _with_size(info: os.stat_result, size: int, mode: int | None = None) -> os.stat_result:
    """``info`` with another st_size (and st_mode): what a file reports that changes under us."""
    fields = list(info[:10])
    fields[stat.ST_SIZE] = size
    if mode is not None:
        fields[stat.ST_MODE] = mode
    return os.stat_result(fields)


@READERS
def test_no_special_file_is_opened(
    reader: Callable[..., object], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    opened: list[object] = []
    real_open = os.open

    def spy(path: object, *args: object) -> int:
        opened.append(path)
        return real_open(path, *args)  # type: ignore[arg-type]

    monkeypatch.setattr(os, "open", spy)
    with pytest.raises(ConfigError, match=r"^it is a folder; allowed: a regular file$"):
        reader(tmp_path, what="it", max_bytes=100)
    assert opened == []  # refused by its type before it was opened


@READERS
def test_a_file_swapped_for_a_folder_after_the_check_is_refused(
    reader: Callable[..., object], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    real_stat = os.stat
    folder = str(tmp_path)

    def looks_regular(path: object, *args: object, **kwargs: object) -> os.stat_result:
        info = real_stat(path, *args, **kwargs)  # type: ignore[arg-type]
        return _with_size(info, 0, stat.S_IFREG | 0o644) if str(path) == folder else info

    monkeypatch.setattr(os, "stat", looks_regular)
    with pytest.raises(ConfigError) as caught:
        reader(folder, what="it", max_bytes=100)
    assert str(caught.value) == "it is a folder; allowed: a regular file"


@READERS
def test_an_open_that_fails_is_one_line(
    reader: Callable[..., object], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "a.txt"
    path.write_bytes(b"data")

    def denied(*args: object) -> int:
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(os, "open", denied)  # root reads every file: the refusal is simulated
    with pytest.raises(ConfigError) as caught:
        reader(path, what="it", max_bytes=100)
    assert str(caught.value) == "it cannot be read: Permission denied"


@READERS
def test_a_file_growing_past_the_limit_by_megabytes_is_refused(
    reader: Callable[..., object], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "growing.bin"
    path.write_bytes(os.urandom(3 << 20))
    real_fstat = os.fstat
    # The descriptor says the file is empty (it was when it was opened); 3 MiB follow.
    monkeypatch.setattr(os, "fstat", lambda fd: _with_size(real_fstat(fd), 0))
    with pytest.raises(ConfigError) as caught:
        reader(path, what="it", max_bytes=(3 << 19) + 5)  # 1.5 MiB: more than one read
    assert str(caught.value) == (
        "it grew while it was read; allowed: a file that is not being written"
    )

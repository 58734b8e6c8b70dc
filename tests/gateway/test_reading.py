"""The one way in (scanvib.gateway.reading): types, sizes, text and structure, in one line."""

from __future__ import annotations

import os
import socket
import string
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import scanvib.gateway.reading as reading
from scanvib.errors import ConfigError, ScanvibError
from scanvib.gateway.reading import (
    MAX_DEPTH,
    MAX_INT_DIGITS,
    check_structure,
    decode_text,
    file_kind,
    parse_json,
    parse_toml,
    read_bytes,
    read_json,
    read_text,
    read_toml,
)


def finishes(call: Callable[[], Any], seconds: float = 5.0) -> Any:
    """``call()`` run in a thread that must end within ``seconds`` (a FIFO must not block)."""
    box: dict[str, Any] = {}

    def run() -> None:
        try:
            box["value"] = call()
        except BaseException as exc:  # handed to the test thread
            box["error"] = exc

    worker = threading.Thread(target=run, daemon=True)
    worker.start()
    worker.join(seconds)
    assert not worker.is_alive(), f"still blocked after {seconds} s"
    if "error" in box:
        raise box["error"]
    return box.get("value")


def refusal(call: Callable[[], Any]) -> str:
    with pytest.raises(ConfigError) as info:
        finishes(call)
    message = str(info.value)
    assert "\n" not in message and "\r" not in message
    return message


def nested(depth: int) -> str:
    """A TOML document whose value nests ``depth`` arrays (the document itself is one level)."""
    return "v = " + "[" * depth + "]" * depth


# --- regular files only, refused by type before opening ---------------------------------------


def test_a_fifo_is_refused_by_its_type_and_never_opened(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    fifo = tmp_path / "a.toml"
    os.mkfifo(fifo)
    opened: list[object] = []
    real_open = os.open
    monkeypatch.setattr(os, "open", lambda *a, **k: opened.append(a) or real_open(*a, **k))
    for call in (
        lambda: read_toml(fifo, what="config file 'a.toml'"),
        lambda: read_json(fifo, what="manifest 'a.toml'"),
        lambda: read_text(fifo, what="log 'a.toml'", max_bytes=100),
    ):
        assert "is a FIFO (named pipe)" in refusal(call)
    assert opened == []


def test_folders_devices_and_sockets_are_refused_by_type(tmp_path: Path) -> None:
    assert refusal(lambda: read_bytes(tmp_path, what="log 'x'", max_bytes=10)) == (
        "log 'x' is a folder; allowed: a regular file"
    )
    message = refusal(lambda: read_bytes("/dev/zero", what="log '/dev/zero'", max_bytes=10))
    assert message == "log '/dev/zero' is a character device; allowed: a regular file"
    path = tmp_path / "s.sock"
    with socket.socket(socket.AF_UNIX) as server:
        server.bind(str(path))
        assert refusal(lambda: read_toml(path, what="scenario 's'")) == (
            "scenario 's' is a socket; allowed: a TOML file"
        )
    assert file_kind(os.stat(tmp_path / "..").st_mode) == "a folder"


def test_a_file_swapped_for_a_fifo_after_the_check_is_refused_on_the_descriptor(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    fifo = tmp_path / "swapped.toml"
    os.mkfifo(fifo)
    regular = os.stat(__file__)  # what the first check saw before the swap
    monkeypatch.setattr(os, "stat", lambda *a, **k: regular)
    message = refusal(lambda: read_toml(fifo, what="config file 'swapped.toml'"))
    assert message == "config file 'swapped.toml' is a FIFO (named pipe); allowed: a TOML file"


def test_missing_and_unnamed_files_are_one_line(tmp_path: Path) -> None:
    message = refusal(lambda: read_bytes(tmp_path / "no.toml", what="config 'no'", max_bytes=9))
    assert message == "config 'no' cannot be read: No such file or directory"
    message = refusal(lambda: read_bytes("a\x00b", what="config 'a'", max_bytes=9))
    assert message == "config 'a' cannot be read: the name holds a NUL byte"


# --- the size limit, before reading ------------------------------------------------------------


def test_the_size_is_checked_on_the_descriptor_before_a_byte_is_read(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "big.toml"
    path.write_bytes(b"a = 1\n" * 100)
    assert read_bytes(path, what="f", max_bytes=600) == b"a = 1\n" * 100  # exactly the limit

    def no_read(*args: object) -> bytes:
        raise AssertionError("read before the size check")

    monkeypatch.setattr(os, "read", no_read)
    assert refusal(lambda: read_bytes(path, what="config 'big'", max_bytes=599)) == (
        "config 'big' is larger than 599 bytes (600); allowed: at most 599 bytes"
    )


def test_a_file_that_grows_while_it_is_read_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "grows.csv"
    path.write_bytes(b"x" * 50)
    real = os.fstat

    def smaller(fd: int) -> os.stat_result:
        fields = list(real(fd))
        fields[6] = 10  # the size at the check: it grew by 40 bytes since
        return os.stat_result(fields)

    monkeypatch.setattr(os, "fstat", smaller)
    assert refusal(lambda: read_bytes(path, what="log 'g'", max_bytes=20)) == (
        "log 'g' grew while it was read; allowed: a file that is not being written"
    )


# --- text ---------------------------------------------------------------------------------------


def test_text_is_utf8_without_nul_and_a_bom_is_dropped() -> None:
    assert decode_text("\ufeffé = 1".encode(), what="f") == "é = 1"
    assert decode_text("a\ufeff".encode(), what="f") == "a\ufeff"  # only a leading one
    assert refusal(lambda: decode_text(b"a\x00b", what="log 'l'")) == (
        "log 'l' is a binary file (it holds NUL bytes); allowed: a text file"
    )
    assert refusal(lambda: decode_text("é".encode("latin-1"), what="log 'l'")) == (
        "log 'l' is not UTF-8 text (byte 0xe9 at offset 0); allowed: a UTF-8 text file"
    )


# --- structure: nesting depth and integer length ------------------------------------------------


@pytest.mark.parametrize("parse", [parse_toml, parse_json])
def test_nesting_is_allowed_to_exactly_max_depth_levels(parse: Callable[..., Any]) -> None:
    deepest = MAX_DEPTH - 1  # arrays inside the document (TOML) or one array level less (JSON)
    if parse is parse_toml:
        text, too_deep = nested(deepest), nested(deepest + 1)
    else:
        text, too_deep = "[" * MAX_DEPTH + "]" * MAX_DEPTH, "[" * 33 + "]" * 33
    value = parse(text, what="x")
    levels, item = 0, value
    while isinstance(item, dict | list):  # count the levels independently of the walker
        levels += 1
        item = next(iter(item.values())) if isinstance(item, dict) else (item[0] if item else 0)
    assert levels == MAX_DEPTH == 32
    assert refusal(lambda: parse(too_deep, what="file 'x'")) == (
        "file 'x' nests values more than 32 deep; allowed: at most 32 levels"
    )


@pytest.mark.parametrize("depth", [100, 3000, 100_000])
def test_deep_nesting_is_one_refusal_not_a_recursion_error(depth: int) -> None:
    assert "nests values more than 32 deep" in refusal(lambda: parse_toml(nested(depth), what="f"))
    assert "nests values more than 32 deep" in refusal(
        lambda: parse_json("[" * depth + "]" * depth, what="f")
    )
    assert "nests values more than 32 deep" in refusal(
        lambda: parse_json('{"a":' * depth + "1" + "}" * depth, what="f")
    )


def test_integers_of_up_to_20_digits_are_accepted() -> None:
    largest = 10**MAX_INT_DIGITS - 1
    assert len(str(largest)) == 20
    assert parse_toml(f"a = {largest}\nb = -{largest}", what="f") == {"a": largest, "b": -largest}
    assert parse_json(f"[{largest}, true, 1e300]", what="f") == [largest, True, 1e300]
    for text in (f"a = {largest + 1}", f"a = -{largest + 1}"):
        assert refusal(lambda text=text: parse_toml(text, what="config 'c'")) == (
            "config 'c' holds an integer of 21 digits; allowed: at most 20 digits"
        )


@pytest.mark.parametrize("digits", [4301, 5000, 20_000])
def test_an_integer_beyond_pythons_conversion_limit_is_one_refusal(digits: int) -> None:
    assert "holds an integer of more than 20 digits" in refusal(
        lambda: parse_toml("seed = " + "9" * digits, what="f")
    )
    assert "holds an integer of more than 20 digits" in refusal(
        lambda: parse_json("[" + "9" * digits + "]", what="f")
    )


def test_check_structure_walks_python_values_without_recursion() -> None:
    value: list[Any] = []
    for _ in range(50_000):  # far beyond Python's recursion limit
        value = [value]
    assert "nests values more than 32 deep" in refusal(lambda: check_structure(value, what="v"))
    assert check_structure({"ok": [True, 10**19, -(10**19)]}, what="v")["ok"][0] is True


def test_malformed_documents_name_the_file_and_position(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("[plant\nks_ms = 1\n")
    message = refusal(lambda: read_toml(path, what="config file 'bad.toml'"))
    assert message.startswith("config file 'bad.toml' is malformed TOML: ") and "line 1" in message
    path.write_text('{"a": }')
    message = refusal(lambda: read_json(path, what="manifest 'bad'"))
    assert message.startswith("manifest 'bad' is not valid JSON: ") and "column 7" in message


# --- properties: it loads, or one line that never quotes the file --------------------------------

SECRET = "Zq7SecretTokenXk"
PIECES = st.sampled_from(
    [SECRET, "=", " = ", "[", "]", "{", "}", '"', "'", "\n", "#", ",", ".", "a", "1", "9" * 30,
     "\x00", "\x1b", "\r", "\ufeff", "é", "\\", "true", "[[x]]", "inf", "1_0", ":", "null"]
)  # fmt: skip
DOCUMENTS = st.one_of(
    st.binary(max_size=200).map(lambda b: SECRET.encode() + b + SECRET.encode()),
    st.lists(PIECES, max_size=40).map(
        lambda parts: "".join(parts).encode("utf-8", "surrogatepass")
    ),
    st.integers(0, 200).map(lambda n: f"# {SECRET}\n{nested(n)}".encode()),
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(raw=DOCUMENTS)
def test_property_any_bytes_load_or_are_one_line_without_the_content(raw: bytes) -> None:
    for parse in (parse_toml, parse_json):
        try:
            text = decode_text(raw, what="file 'doc'")
            parse(text, what="file 'doc'")
        except ScanvibError as exc:
            assert type(exc) is ConfigError
            message = str(exc)
            assert "\n" not in message and message.startswith("file 'doc' ")
            assert SECRET not in message and SECRET[:8] not in message


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(raw=DOCUMENTS, limit=st.integers(0, 300))
def test_property_files_read_or_refused_in_one_line(tmp_path: Path, raw: bytes, limit: int) -> None:
    path = tmp_path / "doc.toml"
    path.write_bytes(raw)
    for read in (read_toml, read_json):
        try:
            read(path, what="config 'doc.toml'", max_bytes=limit)
        except ConfigError as exc:
            message = str(exc)
            assert "\n" not in message and message.startswith("config 'doc.toml' ")
            assert SECRET not in message
            if len(raw) > limit:
                assert f"larger than {limit} bytes" in message
        else:
            assert len(raw) <= limit


TOML_KEYS = st.text(string.ascii_letters + "_", min_size=1, max_size=6)
TOML_VALUES = st.recursive(
    st.one_of(
        st.booleans(),
        st.integers(-(10**25), 10**25),
        st.floats(allow_nan=False),
        st.text(max_size=10),
    ),
    lambda inner: st.one_of(
        st.lists(inner, max_size=3), st.dictionaries(TOML_KEYS, inner, max_size=3)
    ),
    max_leaves=20,
)


def digits_and_depth(value: Any) -> tuple[int, int]:
    """The longest integer (digits) and the deepest nesting (levels) of ``value``, recursively."""
    if isinstance(value, bool) or not isinstance(value, int | list | dict):
        return 0, 0
    if isinstance(value, int):
        return len(str(abs(value))), 0
    children = list(value.values() if isinstance(value, dict) else value)
    inner = [digits_and_depth(c) for c in children] or [(0, 0)]
    return max(d for d, _ in inner), 1 + max(n for _, n in inner)


@settings(max_examples=150, deadline=None)
@given(value=TOML_VALUES)
def test_property_check_structure_refuses_exactly_beyond_the_limits(value: Any) -> None:
    digits, depth = digits_and_depth({"v": value})
    try:
        assert check_structure({"v": value}, what="x") == {"v": value}
    except ConfigError:
        assert digits > MAX_INT_DIGITS or depth > MAX_DEPTH
    else:
        assert digits <= MAX_INT_DIGITS and depth <= MAX_DEPTH


def test_module_limits_are_those_the_docs_promise() -> None:
    assert (reading.MAX_DEPTH, reading.MAX_INT_DIGITS, reading.MAX_TOML_BYTES) == (32, 20, 1 << 20)

"""The one way in: every file scanvib reads is opened, sized, decoded and parsed here.

Every input file (configurations, scenarios, sweep manifests and chunks, rig
logs, test plans, plate profiles, page uploads) passes the same checks, in
this order, before a byte of it is used:

1. **A regular file.** A folder, FIFO, socket or device is refused by its type
   before it is opened (a FIFO would block forever), and again on the opened
   descriptor, which is opened non-blocking so that a file swapped for a FIFO
   between the two checks cannot hang the command either.
2. **A size limit** given by the caller, checked on the descriptor before
   anything is read; a file that grows while it is read is refused.
3. **Text**: no NUL byte, UTF-8 (a leading byte-order mark is dropped).
4. **Structure** (:func:`parse_toml`, :func:`parse_json`): nesting at most
   :data:`MAX_DEPTH` deep and integers of at most :data:`MAX_INT_DIGITS`
   digits, so that neither the parser's recursion nor a huge number can end
   the command with an internal error.

A refusal is one line naming the file as the caller names it (``what``) and
what is allowed. It never quotes the file's content: a scenario pointing at
``/etc/shadow`` learns that the file is not a valid plate, not its first line.

Examples
--------
>>> import tempfile
>>> from pathlib import Path
>>> from scanvib.errors import ConfigError
>>> with tempfile.TemporaryDirectory() as folder:
...     path = Path(folder) / "deep.toml"
...     _ = path.write_text("v = " + "[" * 100 + "]" * 100)
...     try:
...         read_toml(path, what="config file 'deep.toml'")
...     except ConfigError as exc:
...         print(exc)
config file 'deep.toml' nests values more than 32 deep; allowed: at most 32 levels
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
import tomllib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from scanvib.errors import ConfigError, ScanvibError

__all__ = [
    "MAX_DEPTH",
    "MAX_INT_DIGITS",
    "MAX_TOML_BYTES",
    "check_structure",
    "decode_text",
    "file_digest",
    "file_kind",
    "on_read",
    "parse_json",
    "parse_toml",
    "read_bytes",
    "read_json",
    "read_text",
    "read_toml",
]

#: Deepest nesting of arrays and tables accepted in a TOML or JSON input.
MAX_DEPTH = 32
#: Most digits of an integer accepted in a TOML or JSON input (a 64-bit integer has 20).
MAX_INT_DIGITS = 20
#: Default size limit of a TOML input (configurations, scenarios, designs), in bytes.
MAX_TOML_BYTES = 1 << 20

_KINDS = (
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISSOCK, "a socket"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
)


def file_kind(mode: int) -> str | None:
    """What a non-regular file is ("a folder", "a FIFO (named pipe)", ...); None if regular.

    Examples
    --------
    >>> import os
    >>> file_kind(os.stat(".").st_mode)
    'a folder'
    """
    if stat.S_ISREG(mode):
        return None
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


def _reason(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


#: Called with (path, what) for every file :func:`read_bytes` opens (see :func:`on_read`).
_READ_HOOKS: list[Callable[[str, str], None]] = []


def on_read(hook: Callable[[str, str], None]) -> Callable[[str, str], None]:
    """Register ``hook(path, what)``, called for every file this module opens for reading.

    This room sits below every other one and imports none of them; a room
    above that must know each file a command reads registers here instead:
    :mod:`scanvib.io.files` records each one as an input of the current
    command, so that no output can replace it. A hook is registered once
    (registering it again does nothing) and must not raise.

    Examples
    --------
    >>> seen = []
    >>> hook = on_read(lambda path, what: seen.append(what))
    >>> try:
    ...     read_bytes(__file__, what="this module", max_bytes=1 << 20) and seen[-1]
    ... finally:
    ...     _READ_HOOKS.remove(hook)
    'this module'
    """
    if hook not in _READ_HOOKS:
        _READ_HOOKS.append(hook)
    return hook


def _blocks(
    path: str | os.PathLike[str],
    what: str,
    max_bytes: int,
    error: type[ScanvibError],
    allowed: str,
) -> Iterator[bytes]:
    """The blocks of a regular file of at most ``max_bytes``: every check of :func:`read_bytes`.

    The type is checked before the open and again on the descriptor (opened
    non-blocking, so a file swapped for a FIFO cannot hang), the read hooks
    are called, the size is checked before the first read, and a file that
    grows while it is read is refused after its last block.
    """
    try:
        info = os.stat(path)
    except (OSError, ValueError) as exc:  # ValueError: a NUL byte in the name
        reason = _reason(exc) if isinstance(exc, OSError) else "the name holds a NUL byte"
        raise error(f"{what} cannot be read: {reason}") from None
    kind = file_kind(info.st_mode)
    if kind is not None:
        raise error(f"{what} is {kind}; allowed: {allowed}")
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise error(f"{what} cannot be read: {_reason(exc)}") from None
    total = 0
    try:
        info = os.fstat(fd)
        kind = file_kind(info.st_mode)
        if kind is not None:  # swapped between the check and the open
            raise error(f"{what} is {kind}; allowed: {allowed}")
        for hook in _READ_HOOKS:  # an input of the current command (scanvib.io.files)
            hook(os.fspath(path), what)
        if info.st_size > max_bytes:
            raise error(
                f"{what} is larger than {max_bytes} bytes ({info.st_size}); "
                f"allowed: at most {max_bytes} bytes"
            )
        while total <= max_bytes:
            block = os.read(fd, min(1 << 20, max_bytes + 1 - total))
            if not block:
                break
            total += len(block)
            if total <= max_bytes:
                yield block
    except OSError as exc:
        raise error(f"{what} cannot be read: {_reason(exc)}") from None
    finally:
        os.close(fd)
    if total > max_bytes:
        raise error(f"{what} grew while it was read; allowed: a file that is not being written")


def read_bytes(
    path: str | os.PathLike[str],
    *,
    what: str,
    max_bytes: int,
    error: type[ScanvibError] = ConfigError,
    allowed: str = "a regular file",
) -> bytes:
    """The bytes of a regular file of at most ``max_bytes``, checked before it is read.

    Parameters
    ----------
    path : str or os.PathLike
        The file. A symbolic link is followed (an input may be a link).
    what : str
        How messages name the file, e.g. ``"config file 'a.toml'"``.
    max_bytes : int
        The largest size accepted, in bytes.
    error : type
        The exception raised (a :class:`~scanvib.errors.ScanvibError`).
    allowed : str
        What the message offers instead of a non-regular file.

    Raises
    ------
    error
        A missing, unreadable, non-regular, too large or growing file.

    Examples
    --------
    >>> try:
    ...     read_bytes(".", what="log '.'", max_bytes=10)
    ... except ConfigError as exc:
    ...     print(exc)
    log '.' is a folder; allowed: a regular file
    """
    return b"".join(_blocks(path, what, max_bytes, error, allowed))


def decode_text(raw: bytes, *, what: str, error: type[ScanvibError] = ConfigError) -> str:
    """``raw`` as UTF-8 text (a leading byte-order mark dropped); NUL bytes refused.

    Examples
    --------
    >>> decode_text("\\ufeffa = 1".encode(), what="file")
    'a = 1'
    >>> try:
    ...     decode_text(b"a\\xff", what="file 'x'")
    ... except ConfigError as exc:
    ...     print(exc)
    file 'x' is not UTF-8 text (byte 0xff at offset 1); allowed: a UTF-8 text file
    """
    if b"\x00" in raw:
        raise error(f"{what} is a binary file (it holds NUL bytes); allowed: a text file")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(
            f"{what} is not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start}); "
            "allowed: a UTF-8 text file"
        ) from None


def read_text(
    path: str | os.PathLike[str],
    *,
    what: str,
    max_bytes: int,
    error: type[ScanvibError] = ConfigError,
    allowed: str = "a regular file",
) -> str:
    """The UTF-8 text of a regular file: :func:`read_bytes`, then :func:`decode_text`."""
    raw = read_bytes(path, what=what, max_bytes=max_bytes, error=error, allowed=allowed)
    return decode_text(raw, what=what, error=error)


def check_structure(value: Any, *, what: str, error: type[ScanvibError] = ConfigError) -> Any:
    """Refuse nesting deeper than :data:`MAX_DEPTH` or an integer longer than allowed.

    Walks ``value`` (dicts, lists, scalars) without recursion and returns it.

    Examples
    --------
    >>> check_structure({"a": [1, [2, 3]]}, what="x")
    {'a': [1, [2, 3]]}
    >>> try:
    ...     check_structure({"seed": 10**30}, what="config file 'a.toml'")
    ... except ConfigError as exc:
    ...     print(exc)
    config file 'a.toml' holds an integer of 31 digits; allowed: at most 20 digits
    """
    stack: list[tuple[Any, int]] = [(value, 0)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, dict | list):
            if depth >= MAX_DEPTH:
                raise error(
                    f"{what} nests values more than {MAX_DEPTH} deep; "
                    f"allowed: at most {MAX_DEPTH} levels"
                )
            children = item.values() if isinstance(item, dict) else item
            stack.extend((child, depth + 1) for child in children)
        elif (
            isinstance(item, int) and not isinstance(item, bool) and abs(item) >= 10**MAX_INT_DIGITS
        ):
            raise error(
                f"{what} holds an integer of {_digits(item)} digits; "
                f"allowed: at most {MAX_INT_DIGITS} digits"
            )
    return value


def _digits(number: int) -> str:
    """How many digits ``number`` has, as text; beyond Python's ``str`` limit, "more than 20"."""
    try:
        return str(len(str(abs(number))))
    except ValueError:  # more digits than int -> str converts (sys.get_int_max_str_digits)
        return f"more than {MAX_INT_DIGITS}"


def _parse(
    loads: Callable[[str], Any],
    syntax_error: type[ValueError],
    syntax: str,
    text: str,
    what: str,
    error: type[ScanvibError],
) -> Any:
    """``loads(text)`` within the structure limits: the one parse of TOML and JSON alike.

    The parsers recurse (a deep nesting is a RecursionError) and convert
    integers with Python's digit limit (a ValueError): both become refusals,
    and :func:`check_structure` holds the result to :data:`MAX_DEPTH` and
    :data:`MAX_INT_DIGITS`.
    """
    try:
        parsed = loads(text)
    except syntax_error as exc:  # a subclass of ValueError: caught first
        raise error(f"{what} is {syntax}: {exc}") from None
    except RecursionError:
        raise error(
            f"{what} nests values more than {MAX_DEPTH} deep; allowed: at most {MAX_DEPTH} levels"
        ) from None
    except ValueError:  # an integer beyond Python's conversion limit
        raise error(
            f"{what} holds an integer of more than {MAX_INT_DIGITS} digits; "
            f"allowed: at most {MAX_INT_DIGITS} digits"
        ) from None
    return check_structure(parsed, what=what, error=error)


def parse_toml(text: str, *, what: str, error: type[ScanvibError] = ConfigError) -> dict:
    """Parse TOML text within the structure limits; the parser's message names line and column.

    Examples
    --------
    >>> parse_toml("[plant]\\nalpha = 2", what="x")
    {'plant': {'alpha': 2}}
    >>> try:
    ...     parse_toml("a = " + "[" * 3000 + "]" * 3000, what="override")
    ... except ConfigError as exc:
    ...     print(exc)
    override nests values more than 32 deep; allowed: at most 32 levels
    """
    return _parse(tomllib.loads, tomllib.TOMLDecodeError, "malformed TOML", text, what, error)


def parse_json(text: str, *, what: str, error: type[ScanvibError] = ConfigError) -> Any:
    """Parse JSON text within the structure limits.

    Examples
    --------
    >>> parse_json('{"a": [1, 2]}', what="x")
    {'a': [1, 2]}
    >>> try:
    ...     parse_json("[" * 5000, what="manifest 'm.json'")
    ... except ConfigError as exc:
    ...     print(exc)
    manifest 'm.json' nests values more than 32 deep; allowed: at most 32 levels
    """
    return _parse(json.loads, json.JSONDecodeError, "not valid JSON", text, what, error)


def read_toml(
    path: str | os.PathLike[str],
    *,
    what: str | None = None,
    max_bytes: int = MAX_TOML_BYTES,
    error: type[ScanvibError] = ConfigError,
) -> dict:
    """A TOML file through every check of this module.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = Path(folder) / "a.toml"
    ...     _ = path.write_text("[plant]\\nalpha = 2\\n")
    ...     read_toml(path)
    {'plant': {'alpha': 2}}
    """
    what = what or f"file {str(path)!r}"
    text = read_text(path, what=what, max_bytes=max_bytes, error=error, allowed="a TOML file")
    return parse_toml(text, what=what, error=error)


def read_json(
    path: str | os.PathLike[str],
    *,
    what: str | None = None,
    max_bytes: int = MAX_TOML_BYTES,
    error: type[ScanvibError] = ConfigError,
) -> Any:
    """A JSON file through every check of this module."""
    what = what or f"file {str(Path(path))!r}"
    text = read_text(path, what=what, max_bytes=max_bytes, error=error, allowed="a JSON file")
    return parse_json(text, what=what, error=error)


def file_digest(
    path: str | os.PathLike[str],
    *,
    what: str,
    max_bytes: int,
    error: type[ScanvibError] = ConfigError,
    allowed: str = "a regular file",
) -> tuple[str, int]:
    """The SHA-256 (hex) and size of a regular file, read in blocks, never held whole.

    The checks of :func:`read_bytes` (a regular file by type before and after
    the non-blocking open, the size limit on the descriptor, a growing file
    refused), for a file too large to read into memory: a finished sweep table
    checked against the digest its manifest recorded.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = Path(folder) / "t.csv"
    ...     _ = path.write_bytes(b"abc")
    ...     file_digest(path, what="table 't.csv'", max_bytes=3)[0][:16]
    'ba7816bf8f01cfea'
    """
    digest, total = hashlib.sha256(), 0
    for block in _blocks(path, what, max_bytes, error, allowed):
        digest.update(block)
        total += len(block)
    return digest.hexdigest(), total

"""The CSV reader's refusals (scanvib.io.tables), field by field and word for word.

Every refusal names the file; a caller may word each one itself (``messages=``)
from the fields :data:`scanvib.io.tables.MESSAGES` lists, and choose the error
class (``error=``). These tests word the refusals so that each field shows.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from scanvib.errors import ConfigError, ScanvibError
from scanvib.io import tables
from scanvib.io.tables import read_rows, read_table, read_text


class LogError(ScanvibError):
    """A caller's own error class."""


def csv_file(tmp_path: Path, text: str | bytes, name: str = "log.csv") -> Path:
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    return path


def message(call: Callable[..., object], *args: object, **kw: object) -> str:
    """The one line ``call`` refuses with, in the class asked for (``error=``, else ConfigError)."""
    error = kw.get("error", ConfigError)
    with pytest.raises(ScanvibError) as info:
        call(*args, **kw)
    assert type(info.value) is error
    return str(info.value)


def test_a_missing_and_an_unreadable_file_are_told_apart(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    words = {"missing": "M {where} [{reason}] [{error}]",
             "unreadable": "U {where} [{reason}] [{error}]"}  # fmt: skip
    path = tmp_path / "nope.csv"
    assert message(read_text, path, where="log", messages=words) == (
        "M log [No such file or directory] [No such file or directory]"
    )
    real_stat = os.stat

    def stat(p: object, *a: object, **kw: object) -> os.stat_result:
        if os.fspath(p) == str(path):  # type: ignore[arg-type]
            raise failure
        return real_stat(p, *a, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(tables.os, "stat", stat)
    failure: OSError = PermissionError(13, "Permission denied")
    assert message(read_text, path, where="log", messages=words) == (
        "U log [Permission denied] [Permission denied]"
    )
    failure = OSError("the disk said no\nand more")  # no strerror: the first line
    assert message(read_text, path, where="log", messages=words) == (
        "U log [the disk said no] [the disk said no]"
    )
    failure = OSError()  # no text at all: the type
    assert message(read_text, path, where="log", messages=words) == "U log [OSError] [OSError]"


def test_a_name_with_a_nul_byte_is_unreadable(tmp_path: Path) -> None:
    words = {"unreadable": "U {where} [{reason}] [{error}]", "missing": "M"}
    assert message(read_text, "a\0b.csv", where="log", messages=words) == (
        "U log [the name holds a NUL byte] []"
    )
    assert (
        message(read_text, "a\0b.csv")
        == "file 'a\\x00b.csv' cannot be read: the name holds a NUL byte"
    )


def test_the_file_is_named_by_its_path_unless_the_caller_names_it(tmp_path: Path) -> None:
    path = csv_file(tmp_path, b"t,u\x00\n")
    assert message(read_text, path) == (
        f"file {str(path)!r} is a binary file (it holds NUL bytes); allowed: a text CSV"
    )
    empty = csv_file(tmp_path, "# only a comment\n\n", "empty.csv")
    assert message(read_rows, empty) == f"file {str(empty)!r} is empty"
    plan = csv_file(tmp_path, "a,b\n1,2\n", "plan.csv")
    assert message(read_table, plan, ("t",)) == (
        f"file {str(plan)!r} has no column 't' (none of the 2 names of its header row)"
    )


def test_a_file_swapped_after_the_check_is_refused_in_the_callers_class(tmp_path: Path) -> None:
    path = csv_file(tmp_path, "t\n1\n")

    def swap(size: int) -> None:  # the size check passes, then the file becomes a FIFO
        os.unlink(path)
        os.mkfifo(path)

    text = message(read_text, path, where="log", check_size=swap, error=LogError)
    assert text == "log is a FIFO (named pipe); allowed: a CSV file"


def test_undecodable_bytes_give_their_position_and_the_decoders_words(tmp_path: Path) -> None:
    raw = b"t,u\n1,\xff\n"
    path = csv_file(tmp_path, raw)
    try:
        raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        said = str(exc)
    words = {"not_utf8": "{where}: 0x{byte:02x} at {offset}: {error}"}
    assert message(read_text, path, where="log", messages=words) == f"log: 0xff at 6: {said}"
    assert message(read_text, path, where="log") == (
        "log is not UTF-8 text (byte 0xff at offset 6); allowed: a UTF-8 CSV file"
    )


def test_read_rows_keeps_the_header_as_written_and_uses_the_callers_words(tmp_path: Path) -> None:
    path = csv_file(tmp_path, "Time, U \n1,2\n")
    assert read_rows(path).header == ("Time", "U")
    assert read_rows(path, lower=True).header == ("time", "u")
    empty = csv_file(tmp_path, "\n# nothing\n", "empty.csv")
    assert message(read_rows, empty, where="plan", messages={"empty": "nothing in {where}"}) == (
        "nothing in plan"
    )
    binary = csv_file(tmp_path, b"a\x00\n", "bin.csv")
    message(read_rows, binary, error=LogError)
    message(read_table, binary, ("a",), error=LogError)


def test_a_header_alone_has_no_rows(tmp_path: Path) -> None:
    rows = read_rows(csv_file(tmp_path, "# plan\nt,u\n"))
    assert rows.rows == [] and rows.header == ("t", "u") and rows.header_line == "t,u"
    assert rows.lines.dtype == np.int64 and rows.lines.size == 0


def test_a_field_beyond_the_csv_limit_is_not_valid_csv(tmp_path: Path) -> None:
    limit = csv.field_size_limit()
    path = csv_file(tmp_path, "t,u\n1," + "2" * (limit + 1) + "\n")
    try:
        list(csv.reader(["1," + "2" * (limit + 1)]))
    except csv.Error as exc:
        said = str(exc)
    assert message(read_rows, path, where="log") == f"log is not a valid CSV file ({said})"


def test_comment_lines_are_the_callers_choice(tmp_path: Path) -> None:
    path = csv_file(tmp_path, "t\n;skipped\n1\n")
    assert read_table(path, ("t",), comment=";")["t"].tolist() == [1.0]
    assert message(read_table, csv_file(tmp_path, "t\n#1\n", "h.csv"), ("t",), where="log",
                   comment=None) == (
        "log: row 1, column 't' is not a number; allowed: a decimal number such as -1.5e-3"
    )  # fmt: skip


def test_every_missing_column_can_be_named(tmp_path: Path) -> None:
    path = csv_file(tmp_path, "t\n1\n")
    words = {"no_column": "{where}: no {wanted}; missing {missing}"}
    assert message(read_table, path, ("t", "u", "v"), where="log", messages=words) == (
        "log: no u; missing u or v"
    )


def test_a_duplicate_after_an_absent_optional_column_is_refused(tmp_path: Path) -> None:
    path = csv_file(tmp_path, "t,u,u\n1,2,3\n")
    assert message(read_table, path, ("t",), optional=("zz", "u"), where="log") == (
        "log has the column 'u' twice in its header (columns 2 and 3); allowed: each name once"
    )


def test_a_short_row_names_its_line(tmp_path: Path) -> None:
    path = csv_file(tmp_path, "t,u\n# note\n1,2\n\n3\n")
    words = {"fields": "{where}: row {row} (line {line}) has {count} of {width}"}
    assert message(read_table, path, ("t",), where="log", messages=words) == (
        "log: row 2 (line 5) has 1 of 2"
    )


def test_a_value_at_its_limit_is_taken_and_beyond_it_refused(tmp_path: Path) -> None:
    assert read_table(csv_file(tmp_path, "t\n-2.5\n2.5\n"), ("t",), limits={"t": 2.5})[
        "t"
    ].tolist() == [-2.5, 2.5]
    words = {"out_of_range": "{where}: {value!r} as {text} > {limit} {unit}"}
    path = csv_file(tmp_path, "t\n 2.50001\t\n", "over.csv")
    assert message(read_table, path, ("t",), where="log", limits={"*": 2.5}, units={"t": "s"},
                   messages=words) == "log: 2.50001 as 2.50001 > 2.5 s"  # fmt: skip


def test_a_cell_of_other_white_space_is_not_a_number_and_not_blank(tmp_path: Path) -> None:
    path = csv_file(tmp_path, "t,u\n1,\u00a0\n")
    assert message(read_table, path, ("t", "u"), where="log") == (
        "log: row 1, column 'u' is not a number; allowed: a decimal number such as -1.5e-3"
    )
    path = csv_file(tmp_path, "t,u\n1, \t\n", "blank.csv")
    assert message(read_table, path, ("t", "u"), where="log") == "log: row 1, column 'u' is empty"


def test_too_few_rows_counts_the_rows_not_the_columns(tmp_path: Path) -> None:
    path = csv_file(tmp_path, "t,u,v\n1,2,3\n")
    assert message(read_table, path, ("t", "u", "v"), where="log", min_rows=4) == (
        "log has 1 rows; at least 4 are needed"
    )

"""The one CSV reader (scanvib.io.tables): what it accepts, and each refusal in one line."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest

from scanvib.errors import ConfigError, ParameterError
from scanvib.io.tables import MESSAGES, parse_number, read_rows, read_table, read_text


def write(tmp_path: Path, text: str | bytes, name: str = "t.csv") -> Path:
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    return path


def refusal(path: Path, *args: object, **kw: object) -> str:
    with pytest.raises(ConfigError) as info:
        read_table(path, *args, **kw)  # type: ignore[arg-type]
    message = str(info.value)
    assert "\n" not in message
    return message


def test_bom_comments_blank_lines_crlf_and_renamed_columns(tmp_path: Path) -> None:
    text = "\ufeff# exported\r\n\r\ntime, u ,other\r\n0,1.5,a\r\n\r\n0.25,-2e-3,b\r\n  # end\r\n"
    table = read_table(write(tmp_path, text), ("t",), optional=("u", "absent"),
                       rename={"t": "time"})  # fmt: skip
    assert table.header == ("time", "u", "other")
    assert table["t"].tolist() == [0.0, 0.25] and table["u"].tolist() == [1.5, -0.002]
    assert "absent" not in table and table.rows == 2
    assert table.lines.tolist() == [4, 6]  # lines of the file, counting comments and blanks
    assert table["t"].dtype == np.float64


def test_values_round_trip_exactly(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    values = rng.normal(size=(50, 2)) * 10.0 ** rng.integers(-200, 200, size=(50, 2))
    lines = ["a,b"] + [f"{float(x)!r},{float(y)!r}" for x, y in values]
    table = read_table(write(tmp_path, "\n".join(lines)), ("a", "b"))
    np.testing.assert_array_equal(np.column_stack([table["a"], table["b"]]), values)


def test_cells_are_named_by_row_and_column(tmp_path: Path) -> None:
    head = "t,u\n0,0\n"
    path = write(tmp_path, head + "1,abc\n")
    assert refusal(path, ("t", "u"), where="log") == (
        "log: row 2, column 'u' is not a number; allowed: a decimal number such as -1.5e-3"
    )
    path = write(tmp_path, head + "1,nan\n")
    assert "row 2 has a non-finite value in column 'u' (NaN or infinity)" in refusal(
        path, ("t", "u")
    )
    path = write(tmp_path, head + "1\n")
    assert refusal(path, ("t", "u"), where="log") == "log: row 2 has 1 fields, the header has 2"
    path = write(tmp_path, head + "1,2e6\n")
    message = refusal(path, ("t", "u"), where="log", limits={"u": 1e6}, units={"u": "V"})
    assert message == "log: row 2, column 'u' = 2e6 is out of range; allowed: |u| <= 1e+06 V"
    message = refusal(path, ("t", "u"), where="log", limits={"*": 10.0})
    assert message.endswith("allowed: |u| <= 10")  # no unit: no trailing blank


def test_ragged_rows_and_blank_cells(tmp_path: Path) -> None:
    path = write(tmp_path, "x,h,note\n0,1\n1,2,extra,more\n")
    table = read_table(path, ("x", "h"), ragged=True)
    assert table["h"].tolist() == [1.0, 2.0]
    message = refusal(write(tmp_path, "x,h\n0,1\n2\n"), ("x", "h"), ragged=True, where="p")
    assert message == "p: row 2, column 'h' is empty"


def test_missing_columns_header_and_hint(tmp_path: Path) -> None:
    path = write(tmp_path, "T,u\n0,1\n")
    message = refusal(
        path, ("t", "u", "v"), where="log", hint="; map one with --columns {name}=NAME"
    )
    assert message == (
        "log has no column 't' (none of the 2 names of its header row); "
        "map one with --columns t=NAME"
    )
    message = refusal(path, ("t",), rename={"t": "time"}, where="log", hint="; map {name}")
    assert message == "log has no column 'time' (none of the 2 names of its header row)"
    assert read_table(path, ("t",), lower=True)["t"].tolist() == [0.0]


def test_file_level_refusals(tmp_path: Path) -> None:
    assert refusal(tmp_path / "absent.csv", ("t",), where="log") == (
        "log cannot be read: No such file or directory"
    )
    assert refusal(tmp_path, ("t",), where="log") == (
        "log is not a regular file (a folder); allowed: a CSV file"
    )
    path = write(tmp_path, b"t\n\x001\n")
    assert "binary file (it holds NUL bytes)" in refusal(path, ("t",))
    path = write(tmp_path, b"t\n1\xe9\n")
    assert "not UTF-8 text (byte 0xe9 at offset 3)" in refusal(path, ("t",))
    assert refusal(write(tmp_path, "\n# only\n  \n"), ("t",), where="log") == "log is empty"
    assert refusal(write(tmp_path, "t\n1\n"), ("t",), where="log", min_rows=2) == (
        "log has 1 rows; at least 2 are needed"
    )


def test_the_size_check_runs_before_the_file_is_read(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = write(tmp_path, "t\n" + "1\n" * 100)
    seen: list[int] = []

    def too_big(size: int) -> None:
        seen.append(size)
        raise ParameterError(f"the file of {size} bytes is too large")

    def no_open(*args: object, **kw: object) -> object:
        raise AssertionError("opened before the size check")

    monkeypatch.setattr(Path, "open", no_open)
    monkeypatch.setattr(os, "open", no_open)
    with pytest.raises(ParameterError, match="of 202 bytes"):
        read_table(path, ("t",), check_size=too_big)
    assert seen == [os.path.getsize(path)]


def test_a_file_that_grows_while_it_is_read_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = write(tmp_path, "t\n1\n2\n")
    real = os.stat

    def smaller(*args: object, **kw: object) -> os.stat_result:
        info = real(*args, **kw)  # type: ignore[arg-type]
        fields = list(info)
        fields[6] = info.st_size - 2  # st_size at the check: the file grew by 2 bytes since
        return os.stat_result(fields)

    monkeypatch.setattr(os, "stat", smaller)
    assert refusal(path, ("t",), where="log") == (
        "log is larger than 4 bytes (6); allowed: at most 4 bytes"
    )


def test_text_cells_of_a_settings_table(tmp_path: Path) -> None:
    path = write(tmp_path, '\ufeffcontroller.kind, controller.beta\n"paper",1e1\n\n# x\npassive,\n')
    rows = read_rows(path)
    assert rows.header == ("controller.kind", "controller.beta")
    assert rows.rows == [["paper", "1e1"], ["passive", ""]] and rows.lines.tolist() == [2, 5]
    assert rows.header_line == "controller.kind, controller.beta"


def test_wording_and_error_class_are_the_callers(tmp_path: Path) -> None:
    class ProfileError(ConfigError):
        pass

    messages = {"missing": "{where} does not exist", "not_number": "{where}, line {line}: "
                "{column} (column {position}) is not a number"}  # fmt: skip
    with pytest.raises(ProfileError, match=r"^plate does not exist$"):
        read_text(tmp_path / "nope.csv", where="plate", messages=messages, error=ProfileError)
    path = write(tmp_path, "x\n\n\n" + "y" * 50 + "\n")
    with pytest.raises(ProfileError) as info:
        read_table(path, ("x",), where="plate", messages=messages, error=ProfileError)
    assert str(info.value) == "plate, line 4: x (column 1) is not a number"
    assert set(messages) <= set(MESSAGES)  # overrides replace existing entries only


def test_a_quoted_field_spanning_lines_is_numbered_from_its_first_line(tmp_path: Path) -> None:
    path = write(tmp_path, 'x,h\n0,0\n"a\nb",3\n4,5\n')
    message = refusal(path, ("x", "h"), where="p", messages={
        "not_number": "{where}, line {line}: {column} is not a number"})  # fmt: skip
    assert message == "p, line 3: x is not a number"


# --- the callers: rig logs and plate profiles keep their own words ----------------------------


def test_a_profile_with_a_bom_and_upper_case_header_is_read(tmp_path: Path) -> None:
    from scanvib.rig.surface import load_profile_csv

    path = write(tmp_path, "\ufeffX,H\n0,0\n0.1,1e-6\n0.2,0\n0.3,-1e-6\n")
    x, h = load_profile_csv(path)
    assert x.tolist() == [0.0, 0.1, 0.2, 0.3] and h.tolist() == [0.0, 1e-6, 0.0, -1e-6]


def test_profile_refusals_name_the_line_and_plain_numbers(tmp_path: Path) -> None:
    from scanvib.rig.surface import load_profile_csv

    path = write(tmp_path, "x,h\n\n0,0\n0.2,0\n0.1,0\n0.3,0\n")
    with pytest.raises(ConfigError) as info:
        load_profile_csv(path)
    assert str(info.value) == (
        f"surface file '{path}', line 5: x = 0.1 is below the previous x = 0.2; "
        "x must be strictly increasing"
    )
    with pytest.raises(ConfigError, match=r"^surface file '.*' does not exist$"):
        load_profile_csv(tmp_path / "absent.csv")


def test_a_profile_too_large_is_refused_before_it_is_read(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import scanvib.rig.surface as surface

    path = write(tmp_path, "x,h\n" + "".join(f"{i},0\n" for i in range(10)))
    monkeypatch.setattr(surface, "PROFILE_MAX_BYTES", 20)
    with pytest.raises(ConfigError, match=r"is too large to read \(0\.0 MB\); allowed: at most"):
        surface.load_profile_csv(path)


def test_a_log_too_large_for_the_memory_limit_is_refused_naming_the_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from scanvib.identify.logs import read_log

    path = write(tmp_path, "t,u,drive_vel,drive_acc,head_acc\n" + "0,0,0,0,0\n" * 200)
    monkeypatch.setenv("SCANVIB_MEMORY_LIMIT", "1000")
    with pytest.raises(ParameterError, match=rf"log '{path}' \(.*\).*split the log"):
        read_log(path)


# --- issue 23: ambiguous tables, numbers as float() reads them, content and special files ------


def test_a_wanted_name_twice_in_the_header_is_refused_naming_both_positions(
    tmp_path: Path,
) -> None:
    path = write(tmp_path, "t,u,t\n0,1,5\n1,2,6\n")
    assert refusal(path, ("t", "u"), where="log") == (
        "log has the column 't' twice in its header (columns 1 and 3); allowed: each name once"
    )
    path = write(tmp_path, "T,u, t \n0,1,5\n")  # the same name once stripped and lower-cased
    assert "the column 't' twice in its header (columns 1 and 3)" in refusal(
        path, ("t",), lower=True
    )
    path = write(tmp_path, "t,note,note,,\n0,a,b,,\n")  # names nobody reads may repeat
    assert read_table(path, ("t",))["t"].tolist() == [0.0]


def test_two_columns_read_from_one_header_name_are_refused_naming_both(tmp_path: Path) -> None:
    path = write(tmp_path, "t,a,b\n0,1,2\n")
    message = refusal(path, ("t", "a", "b"), rename={"b": "a"}, where="log")
    assert message == (
        "log: 'a' and 'b' both read the column 'a'; allowed: a column of their own for each"
    )
    table = read_table(path, ("t", "a"), optional=("b",), rename={"b": "b"})
    assert table["a"].tolist() == [1.0] and table["b"].tolist() == [2.0]


NOT_NUMBERS = ["1_000", "1_0", "٣", "１", "0x10", "0b1", "1e", "e5", "--1", "1.2.3", "\u00a01",
               "1\u2003", "\u20031", "in f", "nanx", "١٢"]  # fmt: skip
NUMBERS = {" 1 ": 1.0, "\t-2.5e-3\t": -2.5e-3, "+.5": 0.5, "5.": 5.0, "1E5": 1e5, "007": 7.0,
           "-0": -0.0, "1e-400": 0.0}  # fmt: skip


@pytest.mark.parametrize("cell", NOT_NUMBERS)
def test_a_cell_is_a_plain_decimal_number_not_whatever_float_takes(
    tmp_path: Path, cell: str
) -> None:
    path = write(tmp_path, f"t,u\n0,0\n1,{cell}\n")
    assert refusal(path, ("t", "u"), where="log") == (
        "log: row 2, column 'u' is not a number; allowed: a decimal number such as -1.5e-3"
    )
    assert parse_number(cell) is None


@pytest.mark.parametrize(("cell", "value"), sorted(NUMBERS.items()))
def test_plain_decimal_numbers_are_read_as_python_reads_them(
    tmp_path: Path, cell: str, value: float
) -> None:
    path = write(tmp_path, f"t,u\n0,{cell}\n")
    read = read_table(path, ("t", "u"))["u"][0]
    assert read == value == float(cell) and math.copysign(1, read) == math.copysign(1, value)


@pytest.mark.parametrize("cell", ["nan", "NaN", "-inf", "+Infinity", "1e999", "-1e400000"])
def test_non_finite_cells_and_overflow_are_refused_as_not_finite(tmp_path: Path, cell: str) -> None:
    path = write(tmp_path, f"t,u\n0,{cell}\n")
    assert refusal(path, ("t", "u"), where="log") == (
        "log: row 1 has a non-finite value in column 'u' (NaN or infinity); "
        "remove or repair the row"
    )
    assert not math.isfinite(parse_number(cell))  # type: ignore[arg-type]


SECRET = "root:$6$Zk9secret"


@pytest.mark.parametrize(
    "text",
    [
        f"{SECRET}:19000:0:99999:7:::\nbin:*:1:\n",  # a password file given as a table
        f"t,u\n0,{SECRET}\n",
        f"t,u,{SECRET}\n0,1\n",  # ragged row after a secret header name
        f"{SECRET},u\n0,1\n",
        f"t,u\n0,1\n1,2,{SECRET}\n",
        f't,u\n0,"{SECRET}\n"\n',
    ],
)
def test_no_refusal_quotes_the_file(tmp_path: Path, text: str) -> None:
    from scanvib.identify.logs import read_log
    from scanvib.rig.surface import load_profile_csv

    path = write(tmp_path, text)
    messages = []
    for call in (
        lambda: read_table(path, ("t", "u")),
        lambda: read_table(path, ("t", "u"), ragged=True),  # may load: the secret is not read
        lambda: load_profile_csv(path),
        lambda: read_log(path, min_rows=1),
    ):
        try:
            call()
        except ConfigError as exc:
            messages.append(str(exc))
    assert len(messages) >= 3
    for message in messages:
        assert "\n" not in message and "Zk9secret" not in message and "$6$" not in message


def test_a_fifo_or_a_device_is_refused_by_its_type_and_never_opened(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    fifo = tmp_path / "log.csv"
    os.mkfifo(fifo)

    def no_open(*args: object, **kw: object) -> object:
        raise AssertionError("a special file was opened")

    monkeypatch.setattr(os, "open", no_open)
    assert refusal(fifo, ("t",), where="log") == (
        "log is not a regular file (a FIFO (named pipe)); allowed: a CSV file"
    )
    assert refusal(Path("/dev/null"), ("t",), where="log") == (
        "log is not a regular file (a character device); allowed: a CSV file"
    )


def test_the_read_goes_through_the_one_way_in(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import scanvib.io.tables as tables

    seen: list[tuple[str, int]] = []
    real = tables.read_bytes

    def spy(path: object, **kw: object) -> bytes:
        seen.append((str(kw["what"]), int(kw["max_bytes"])))  # type: ignore[call-overload]
        return real(path, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(tables, "read_bytes", spy)
    path = write(tmp_path, "t\n1\n")
    assert read_table(path, ("t",), where="log 'x'")["t"].tolist() == [1.0]
    assert seen == [("log 'x'", 4)]  # the size of the file at the check, no more

"""The rig-log format (issue 7): reading, writing, column mapping, refusals, resampling."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from scanvib.identify.logs import (
    LOG_COLUMNS,
    Log,
    LogError,
    LogWarning,
    log_from_samples,
    parse_columns,
    read_input,
    read_log,
    write_log,
)


def sample_log(n: int = 300, h: float = 1e-3) -> Log:
    rng = np.random.default_rng(1)
    t = np.arange(n) * h
    return Log(t=t, u=np.where(t > 0.1, 1.5, 0.0), drive_vel=np.sin(t),
               drive_acc=rng.normal(0.4, 0.1, n), head_acc=rng.normal(-0.4, 0.1, n))  # fmt: skip


def write(path: Path, header: str, rows: np.ndarray | list[str]) -> Path:
    lines = [header] + ([",".join(f"{v:.17g}" for v in r) for r in rows]
                        if isinstance(rows, np.ndarray) else list(rows))  # fmt: skip
    path.write_text("\n".join(lines) + "\n")
    return path


def test_write_read_round_trip_is_exact(tmp_path: Path) -> None:
    log = sample_log()
    write_log(tmp_path / "a.csv", log)
    assert (tmp_path / "a.csv").read_text().splitlines()[0] == ",".join(LOG_COLUMNS)
    back = read_log(tmp_path / "a.csv")
    for name in LOG_COLUMNS:
        np.testing.assert_array_equal(getattr(back, name), getattr(log, name))
    np.testing.assert_array_equal(back.rel_acc, log.head_acc - log.drive_acc)
    assert back.rate == pytest.approx(1000.0) and back.n == 300 and back.jitter == 0.0
    assert back.drive_pos is None
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # atomic


def test_column_mapping_optional_and_ignored_columns(tmp_path: Path) -> None:
    log = sample_log()
    data = np.column_stack([log.t, log.u, log.drive_vel, log.drive_acc, log.head_acc,
                            np.cumsum(log.drive_vel) * 1e-3])  # fmt: skip
    rows = [",".join(f"{v:.17g}" for v in r) + ",note" for r in data]
    path = write(tmp_path / "klipper.csv", "# exported by a rig\ntime,u,speed,accel_y,accel_x,"
                 "drive_pos,comment", rows)  # fmt: skip
    columns = parse_columns(["t=time", "drive_vel=speed", "drive_acc=accel_y",
                             "head_acc = accel_x"])  # fmt: skip
    back = read_log(path, columns)
    np.testing.assert_array_equal(back.head_acc, log.head_acc)
    np.testing.assert_array_equal(back.drive_vel, log.drive_vel)
    assert back.drive_pos is not None and back.drive_pos[-1] == pytest.approx(data[-1, 5])
    with pytest.raises(LogError, match=r"has no column 't' .*; map one with --columns t=NAME"):
        read_log(path)


@pytest.mark.parametrize(
    ("items", "text"),
    [(["head_acc"], "--columns 'head_acc' is invalid"), (["speed=drive_vel"], "NAME in t, u"),
     (["t="], "is invalid")],
)  # fmt: skip
def test_bad_column_mappings(items: list[str], text: str) -> None:
    with pytest.raises(LogError, match=text):
        parse_columns(items)


GOOD = ["0.{:03d},0,0,0.1,0.2".format(i) for i in range(150)]  # noqa: UP032


@pytest.mark.parametrize(
    ("header", "rows", "text"),
    [
        ("t,u,drive_vel,drive_acc", [r.rsplit(",", 1)[0] for r in GOOD],
         "has no column 'head_acc'"),
        ("t,u,drive_vel,drive_acc,head_acc", [*GOOD[:50], GOOD[49], *GOOD[51:]],
         "time does not increase at row 51"),
        ("t,u,drive_vel,drive_acc,head_acc", [*GOOD[:60], GOOD[80], *GOOD[61:]],
         "time does not increase at row 62"),
        ("t,u,drive_vel,drive_acc,head_acc", [*GOOD[:10], "0.010,0,nan,0.1,0.2", *GOOD[11:]],
         "row 11 has a non-finite value in column 'drive_vel' (NaN or infinity)"),
        ("t,u,drive_vel,drive_acc,head_acc", [*GOOD[:10], "0.010,inf,0,0.1,0.2", *GOOD[11:]],
         "non-finite value in column 'u'"),
        ("t,u,drive_vel,drive_acc,head_acc", [*GOOD[:10], "0.010,0,0,,0.2", *GOOD[11:]],
         "row 11, column 'drive_acc' is empty"),
        ("t,u,drive_vel,drive_acc,head_acc", [*GOOD[:10], "0.010,0,0,0.1", *GOOD[11:]],
         "row 11 has 4 fields, the header has 5"),
        ("t,u,drive_vel,drive_acc,head_acc", GOOD[:99], "has 99 rows; at least 100 are needed"),
        ("t,u,drive_vel,drive_acc,head_acc", [*GOOD[:50], *GOOD[70:]], "has a gap of 0.021 s"),
    ],
)  # fmt: skip
def test_bad_logs_are_refused_with_one_line(
    header: str, rows: list[str], text: str, tmp_path: Path
) -> None:
    path = write(tmp_path / "bad.csv", header, rows)
    with pytest.raises(LogError) as info:
        read_log(path)
    assert text in str(info.value) and "\n" not in str(info.value)


def test_unreadable_and_empty_files(tmp_path: Path) -> None:
    with pytest.raises(LogError, match="cannot be read"):
        read_log(tmp_path / "missing.csv")
    (tmp_path / "empty.csv").write_text("\n# only a comment\n")
    with pytest.raises(LogError, match="is empty"):
        read_log(tmp_path / "empty.csv")


def test_non_uniform_sampling_is_resampled_with_a_warning(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    n = 400
    t = np.arange(n) * 1e-3 + rng.uniform(-2e-4, 2e-4, n)
    t[0] = 0.0
    u = np.where(t > 0.2, 2.0, 0.0)
    data = np.column_stack([t, u, 3.0 * t, np.ones(n), 1.0 - 2.0 * t])
    path = write(tmp_path / "jitter.csv", ",".join(LOG_COLUMNS), data)
    with pytest.warns(LogWarning, match=r"steps vary by up to \d+(\.\d+)?% .* resampled") as rec:
        log = read_log(path)
    assert "uniform samples at" in str(rec[0].message)
    assert 0.2 < log.jitter < 0.5
    steps = np.diff(log.t)
    np.testing.assert_allclose(steps, steps[0], rtol=1e-9)
    np.testing.assert_allclose(log.drive_vel, 3.0 * log.t, atol=1e-12)  # linear: exact
    np.testing.assert_allclose(log.head_acc, 1.0 - 2.0 * log.t, atol=1e-12)
    # u is held: each resampled value is the last recorded one at or before the grid time
    expect = u[np.searchsorted(t, log.t + 1e-12, side="right") - 1]
    np.testing.assert_array_equal(log.u, expect)
    assert set(np.unique(log.u)) <= {0.0, 2.0}


def test_read_input_and_samples(tmp_path: Path) -> None:
    path = write(tmp_path / "plan.csv", "t,u", np.column_stack([np.arange(5) * 0.01, np.arange(5)]))
    t, u = read_input(path)
    np.testing.assert_array_equal(u, np.arange(5))
    samples = np.column_stack([t, t * 2, t * 3, t * 4, t * 5, t * 6])
    log = log_from_samples(samples)
    np.testing.assert_array_equal(log.u, t * 6)  # the applied u, not the command
    np.testing.assert_array_equal(log.head_acc, t * 4)


HEADER = ",".join(LOG_COLUMNS)


@pytest.mark.parametrize(
    "prefix", ["", "# exported by a spreadsheet\n"], ids=["header first", "comment first"]
)
def test_a_byte_order_mark_is_accepted(prefix: str, tmp_path: Path) -> None:
    log = sample_log()
    write_log(tmp_path / "plain.csv", log)
    text = (tmp_path / "plain.csv").read_text()
    (tmp_path / "bom.csv").write_bytes(b"\xef\xbb\xbf" + (prefix + text).encode())
    back = read_log(tmp_path / "bom.csv")
    for name in LOG_COLUMNS:
        np.testing.assert_array_equal(getattr(back, name), getattr(log, name))
    (tmp_path / "plan.csv").write_bytes(b"\xef\xbb\xbft,u\n0,1\n0.5,2\n")
    t, u = read_input(tmp_path / "plan.csv")
    np.testing.assert_array_equal(t, [0.0, 0.5])
    np.testing.assert_array_equal(u, [1.0, 2.0])


@pytest.mark.parametrize(
    ("content", "text"),
    [
        ((HEADER + "\n0,0,0,0,0\n").encode("utf-16"), "is a binary file"),  # NUL bytes
        (HEADER.encode() + b"\n0,0,0,0,\xe9\n", "is not UTF-8 text (byte 0xe9 at offset"),
        (bytes(range(256)) * 4, "is a binary file"),
        (b"\x89PNG\r\n\x1a\n" + bytes(100), "is a binary file"),
        ("t;u\n1;2\n".encode("latin-1") + b"\xff\xfe", "is not UTF-8 text"),
    ],
    ids=["utf-16", "latin-1 letter", "all bytes", "png", "trailing bytes"],
)
def test_binary_and_non_utf8_files_are_one_config_error(
    content: bytes, text: str, tmp_path: Path
) -> None:
    from scanvib.errors import ConfigError

    path = tmp_path / "bad.csv"
    path.write_bytes(content)
    for reader in (read_log, read_input):
        with pytest.raises(ConfigError) as info:
            reader(path)
        assert text in str(info.value) and "\n" not in str(info.value)
        assert isinstance(info.value, LogError)


@pytest.mark.parametrize(
    ("row", "column", "allowed"),
    [
        ("0.010,1e300,0,0.1,0.2", "'u' = 1e300", "|u| <= 1e+06 input units"),
        ("0.010,0,0,0.1,1e308", "'head_acc' = 1e308", "|head_acc| <= 100000 m/s²"),
        ("0.010,0,-1e3,0.1,0.2", "'drive_vel' = -1e3", "|drive_vel| <= 100 m/s"),
        ("0.010,0,0,-2e5,0.2", "'drive_acc' = -2e5", "|drive_acc| <= 100000 m/s²"),
        ("1e8,0,0,0.1,0.2", "'t' = 1e8", "|t| <= 1e+07 s"),
    ],
)
def test_values_outside_the_physical_range_are_refused(
    row: str, column: str, allowed: str, tmp_path: Path
) -> None:
    path = write(tmp_path / "bad.csv", HEADER, [*GOOD[:10], row, *GOOD[11:]])
    with pytest.raises(LogError) as info:
        read_log(path)
    message = str(info.value)
    assert f"row 11, column {column} is out of range; allowed: {allowed}" in message
    assert "\n" not in message


def test_the_range_limits_are_inclusive_and_apply_to_input_files(tmp_path: Path) -> None:
    rows = [*GOOD[:10], "0.010,-1e6,100,1e5,-1e5", *GOOD[11:]]
    log = read_log(write(tmp_path / "edge.csv", HEADER, rows))
    assert log.u[10] == -1e6 and log.drive_vel[10] == 100.0 and log.head_acc[10] == -1e5
    path = write(tmp_path / "plan.csv", "t,u", ["0,0", "0.001,2e6"])
    with pytest.raises(LogError, match=r"row 2, column 'u' = 2e6 is out of range"):
        read_input(path)


def test_files_that_are_not_regular_or_too_big_are_refused_before_reading(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from scanvib.errors import ParameterError

    with pytest.raises(LogError, match="is not a regular file"):
        read_log(tmp_path)  # a folder
    with pytest.raises(LogError, match="'/dev/zero' is not a regular file"):
        read_log("/dev/zero")  # endless: must not be read at all
    path = write(tmp_path / "big.csv", HEADER, GOOD)
    size = path.stat().st_size
    monkeypatch.setenv("SCANVIB_MEMORY_LIMIT", str(10 * size))  # < 16 bytes per file byte

    def no_reading(self: Path) -> bytes:
        raise AssertionError("the file was read before its size was checked")

    monkeypatch.setattr(Path, "read_bytes", no_reading)
    with pytest.raises(ParameterError) as info:
        read_log(path)
    message = str(info.value)
    assert f"log {str(path)!r} ({size / 1e3:.3g} kB) is too large" in message
    assert "allowed: a file of at most" in message and "\n" not in message
    monkeypatch.undo()
    assert read_log(path).n == len(GOOD)


@pytest.mark.parametrize(
    ("step", "ok"), [(1e-9, False), (1e-6, False), (1e-5, True), (0.1, True), (0.2, False)]
)
def test_check_rate_bounds(step: float, ok: bool) -> None:
    from scanvib.identify.logs import check_rate

    if ok:
        check_rate(1.0 / step, "log 'x.csv'")
        return
    with pytest.raises(LogError) as info:
        check_rate(1.0 / step, "log 'x.csv'")
    assert f"log 'x.csv' is sampled at {1.0 / step:.6g} Hz, out of range" in str(info.value)
    assert "allowed: 10 Hz to 100000 Hz" in str(info.value)


# --- issue 23: ambiguous logs ------------------------------------------------------------------


@pytest.mark.parametrize(
    ("items", "first", "second", "column"),
    [
        (["head_acc=drive_acc"], "drive_acc", "head_acc", "drive_acc"),
        (["head_acc=x", "drive_acc=x"], "drive_acc", "head_acc", "x"),
        (["t=u"], "t", "u", "u"),
        (["head_acc=drive_pos"], "head_acc", "drive_pos", "drive_pos"),
    ],
)
def test_two_names_mapped_to_one_column_are_refused_naming_both(
    items: list[str], first: str, second: str, column: str
) -> None:
    with pytest.raises(LogError) as info:
        parse_columns(items)
    assert str(info.value) == (
        f"--columns reads {first} and {second} from one CSV column {column!r}; allowed: one each"
    )


def test_a_swap_of_two_columns_is_a_mapping_of_its_own() -> None:
    assert parse_columns(["head_acc=drive_acc", "drive_acc=head_acc"]) == {
        "head_acc": "drive_acc",
        "drive_acc": "head_acc",
    }


@pytest.mark.parametrize(
    ("header", "column", "positions"),
    [
        ("t,u,drive_vel,drive_acc,head_acc,head_acc", "head_acc", (5, 6)),
        ("t,t,u,drive_vel,drive_acc,head_acc", "t", (1, 2)),
        ("t,u,drive_vel,drive_acc,head_acc,drive_pos,drive_pos", "drive_pos", (6, 7)),
    ],
)
def test_a_log_with_a_column_twice_is_refused_naming_it_and_both_positions(
    tmp_path: Path, header: str, column: str, positions: tuple[int, int]
) -> None:
    width = header.count(",") + 1
    rows = [",".join([f"{i / 1000:.3f}"] + ["0"] * (width - 1)) for i in range(150)]
    path = write(tmp_path / "dup.csv", header, rows)
    with pytest.raises(LogError) as info:
        read_log(path)
    assert str(info.value) == (
        f"log {str(path)!r} has the column {column!r} twice in its header "
        f"(columns {positions[0]} and {positions[1]}); allowed: each name once"
    )


def test_two_roles_read_from_one_column_are_refused_by_the_reader_too(tmp_path: Path) -> None:
    path = write(tmp_path / "rig.csv", "t,u,drive_vel,drive_acc,head_acc", GOOD)
    with pytest.raises(LogError) as info:
        read_log(path, {"head_acc": "drive_acc"})  # not through parse_columns
    assert str(info.value) == (
        f"log {str(path)!r}: drive_acc and head_acc would both be read from the column "
        "'drive_acc'; allowed: a column of its own for each"
    )


@pytest.mark.parametrize("cell", ["1_000", "٣", "0x10", "1e5_0"])
def test_a_number_python_would_take_but_a_log_must_not_is_refused(
    tmp_path: Path, cell: str
) -> None:
    rows = [*GOOD[:10], f"0.010,{cell},0,0.1,0.2", *GOOD[11:]]
    path = write(tmp_path / "rig.csv", "t,u,drive_vel,drive_acc,head_acc", rows)
    with pytest.raises(LogError) as info:
        read_log(path)
    assert str(info.value) == (
        f"log {str(path)!r}: row 11, column 'u' is not a number; "
        "allowed: a decimal number such as -1.5e-3"
    )

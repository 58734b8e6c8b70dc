"""Fuzz of the ways in (issue 23): random values, nesting, bytes and CSV text.

Every input path of the package either loads what it is given or refuses it
with one :class:`~scanvib.errors.ScanvibError` whose message is one line; no
other exception type, no hang, and a refusal never repeats the file's content:
a random secret token placed in a file (in a comment, among its bytes, as a
cell or a header name) never appears in the message.
"""

from __future__ import annotations

import datetime as dt
import string
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import tomli_w
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from hypothesis.control import currently_in_test_context

from scanvib.config.params import SECTIONS
from scanvib.config.sources import build, load_config
from scanvib.errors import ScanvibError
from scanvib.identify.logs import LogWarning, read_log
from scanvib.suite import read_scenario
from test_hostile import Cli, cli  # noqa: F401  (the in-process runner and its fixture)

SECRET = "Qx9FuzzSecretWv"
KEYS = sorted(f"{s}.{k}" for s, cls in SECTIONS.items() for k in cls.__dataclass_fields__)
FUNCTION_SCOPED = [HealthCheck.function_scoped_fixture, HealthCheck.too_slow]


def one_line_refusal(call: Callable[[], Any], secret: str | None = None) -> Any:
    """``call()``, or the one-line refusal it raises (asserted); anything else fails the test."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", LogWarning)  # a resampled log: a usable outcome
            result = call()
        if currently_in_test_context():  # the share of each outcome: --hypothesis-show-statistics
            event("loaded")
        return result
    except ScanvibError as exc:
        message = str(exc)
        if currently_in_test_context():
            event(f"refused: {type(exc).__name__}")
        assert message and "\n" not in message and "\r" not in message, repr(message)
        if secret is not None:
            assert secret not in message, message
        return exc


def wrapped(value: Any, depth: int) -> Any:
    for _ in range(depth):
        value = [value]
    return value


# --- values: what a TOML value can be, and Python beyond it ------------------------------------

CONTROL_TEXT = st.text(st.sampled_from("ab \t\n\r\x00\x07\x1b\x7f\x85\u202e|é٣"), max_size=12)
SCALARS = st.one_of(
    st.booleans(),
    st.integers(),
    st.builds(
        lambda n, sign: sign * 10**n - sign,
        st.integers(0, 5000) | st.sampled_from([20, 21, 4299, 4300, 4301, 5000]),
        st.sampled_from([1, -1]),
    ),
    st.sampled_from([10**19, 10**20, -(10**20), 0, -1, 2**63]),
    st.floats(),
    st.sampled_from([1e-320, 5e-324, 1e308, -0.0, float("nan"), float("inf")]),
    CONTROL_TEXT,
    st.datetimes(),
    st.dates(),
    st.times(),
)
VALUES = st.builds(
    wrapped,
    st.recursive(SCALARS, lambda inner: st.lists(inner, max_size=3), max_leaves=6),
    st.integers(0, 200),
)


@settings(max_examples=250, deadline=None)
@given(key=st.sampled_from(KEYS), value=VALUES, nested=st.booleans())
def test_property_any_override_value_loads_or_is_one_line(
    key: str, value: Any, nested: bool
) -> None:
    section, name = key.split(".")
    overrides = {section: {name: value}} if nested else {key: value}
    result = one_line_refusal(lambda: load_config(overrides=overrides))
    if isinstance(result, ScanvibError):
        assert key in str(result) or section in str(result), str(result)


PIECES = st.sampled_from(
    ["[", "]", "[[", "]]", "{", "}", "{a = 1}", ",", '"', "'", "1", "9" * 25, "9" * 5000, "-",
     "1_000", "0x10", "inf", "nan", "true", "1979-05-27", "e5", ".", " ", "é", "٣", "\x1b",
     "\\", "#", "=", "paper", "[" * 3000, "]" * 3000]
)  # fmt: skip
SET_TEXT = st.lists(PIECES, max_size=12).map("".join)


@settings(max_examples=200, deadline=None)
@given(key=st.sampled_from(KEYS), text=SET_TEXT)
def test_property_any_set_text_loads_or_is_one_line(key: str, text: str) -> None:
    result = one_line_refusal(lambda: build("paper", overrides=[f"{key}={text}"]))
    if isinstance(result, ScanvibError):
        assert key.split(".")[0] in str(result), str(result)


@settings(max_examples=40, deadline=None, suppress_health_check=FUNCTION_SCOPED)
@given(key=st.sampled_from(KEYS), text=SET_TEXT)
def test_property_set_on_the_command_line_is_exit_0_or_2(
    cli: Cli,  # noqa: F811
    key: str,
    text: str,
) -> None:
    res = cli.run("config", "--set", f"{key}={text}", timeout=30)
    assert "Traceback" not in res.err, res
    assert res.code in (0, 2), res
    if res.code == 2:
        assert len(res.errors) == 1 and len(res.err.strip().splitlines()) == 1, res


def test_the_issue_reproductions_of_class_3(cli: Cli) -> None:  # noqa: F811
    deep = "[" * 3000 + "]" * 3000
    for item, field in (
        (f"plant.ks_ms={deep}", "plant.ks_ms"),
        ("sensors.seed=" + "9" * 5000, "sensors.seed"),
    ):
        res = cli.run("config", "--set", item, timeout=30)
        assert res.code == 2 and len(res.errors) == 1, res
        assert field in res.message and "allowed: at most" in res.message, res
    (cli.root / "deep.toml").write_text(f"[plant]\nks_ms = {deep}\n")
    (cli.root / "big.toml").write_text("[sensors]\nseed = " + "9" * 5000 + "\n")
    for name in ("deep.toml", "big.toml"):
        res = cli.run("config", "--config", name, timeout=30)
        assert res.code == 2 and len(res.errors) == 1, res
        assert f"config file '{name}'" in res.message and "allowed: at most" in res.message, res


# --- files: random bytes and random TOML documents, as configs and scenarios -------------------

TOKEN_BYTES = st.binary(max_size=120).map(lambda b: b + SECRET.encode() + b)
KEY_TEXT = st.text(string.ascii_lowercase + "_", min_size=1, max_size=8)


def toml_value(value: Any) -> Any:
    """``value`` as tomli_w can write it (TOML has nan and inf, but no naive-time offsets)."""
    if isinstance(value, list):
        return [toml_value(v) for v in value]
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 2**63:
        return "big"  # TOML holds 64-bit integers; longer ones come as raw text (``extra``)
    if isinstance(value, dt.time) and value.tzinfo is not None:
        return value.replace(tzinfo=None)
    return value


@st.composite
def toml_documents(draw: st.DrawFn) -> bytes:
    """A TOML document of known and unknown sections and keys, the secret in a comment."""
    doc: dict[str, dict[str, Any]] = {}
    for _ in range(draw(st.integers(0, 4))):
        key = draw(st.sampled_from(KEYS))
        section, name = key.split(".")
        if draw(st.booleans()):
            name = draw(KEY_TEXT)
        doc.setdefault(section, {})[name] = toml_value(
            draw(SCALARS | st.lists(SCALARS, max_size=3))
        )
    if draw(st.booleans()):
        doc["scenario"] = {"description": draw(CONTROL_TEXT.filter(lambda s: "\x00" not in s))}
    try:
        text = tomli_w.dumps(doc)
    except (TypeError, ValueError):
        text = ""
    depth = draw(st.integers(0, 200))
    extra = draw(
        st.sampled_from(["", f"[plant]\nks_ms = {'[' * depth}{']' * depth}\n",
                         "[sensors]\nseed = " + "9" * draw(st.integers(1, 5000)) + "\n"])
    )  # fmt: skip
    return f"# {SECRET}\n{text}{extra}# {SECRET}\n".encode()


FILES = st.one_of(TOKEN_BYTES, toml_documents())


@settings(max_examples=120, deadline=None, suppress_health_check=FUNCTION_SCOPED)
@given(raw=FILES)
def test_property_any_config_file_loads_or_is_one_line_without_its_content(
    tmp_path: Path, raw: bytes
) -> None:
    path = tmp_path / "cfg.toml"
    path.write_bytes(raw)
    result = one_line_refusal(lambda: load_config(path), secret=SECRET)
    if isinstance(result, ScanvibError) and str(result).startswith("config file"):
        assert f"config file {str(path)!r}" in str(result)


@settings(max_examples=80, deadline=None, suppress_health_check=FUNCTION_SCOPED)
@given(raw=FILES)
def test_property_any_scenario_file_loads_or_is_one_line_without_its_content(
    tmp_path: Path, raw: bytes
) -> None:
    path = tmp_path / "fz.toml"
    path.write_bytes(raw)
    result = one_line_refusal(lambda: read_scenario(path), secret=SECRET)
    if isinstance(result, ScanvibError):
        assert f"scenario file {str(path)!r}" in str(result), str(result)
    else:
        # every character drawn is printable or a control; a tab is kept, controls escaped
        assert all(ch == "\t" or ch.isprintable() for ch in result.description), result


# --- CSV text as rig logs ------------------------------------------------------------------------

HEADER_NAMES = st.sampled_from(
    ["t", "u", "drive_vel", "drive_acc", "head_acc", "drive_pos", "T", " t", "\ufefft", "",
     SECRET, "x\x1by"]
)  # fmt: skip
CELLS = st.one_of(
    st.floats(-1e3, 1e3).map(repr),
    st.sampled_from(
        ["1_000", "nan", "inf", "-inf", "٣", "0x10", " 1 ", "1e999", "", "\x00", "\ufeff1",
         "1\x0c", SECRET, "\x1b[2J", '"1,2"', "１", "1e5", "+.5", "5.", "1__0", "\u00a01"]
    ),
)  # fmt: skip


@st.composite
def csv_logs(draw: st.DrawFn) -> str:
    if draw(st.booleans()):  # the five columns in any order, and a few more names
        header = draw(st.permutations(["t", "u", "drive_vel", "drive_acc", "head_acc"]))
        header += draw(st.lists(HEADER_NAMES, max_size=2))
    else:
        header = draw(st.lists(HEADER_NAMES, min_size=1, max_size=7))
    lines = [",".join(header)]
    n = draw(st.integers(0, 8))
    for i in range(n):
        width = len(header) + draw(st.sampled_from([0, 0, 0, -1, 1]))
        if draw(st.integers(0, 3)) == 0:  # mostly well formed rows, some random ones
            cells = [draw(CELLS) for _ in range(max(width, 0))]
        else:
            cells = [
                f"{i * 1e-3!r}" if h.strip(" \ufeff").lower() == "t" else "0.5" for h in header
            ]
        lines.append(",".join(cells))
    prefix = draw(st.sampled_from(["", "\ufeff", "# rig\n", "\n"]))
    newline = draw(st.sampled_from(["\n", "\r\n", "\r"]))
    return prefix + newline.join(lines) + newline


@settings(max_examples=200, deadline=None, suppress_health_check=FUNCTION_SCOPED)
@given(text=csv_logs(), columns=st.sampled_from([None, {"head_acc": "T"}, {"t": SECRET}]))
def test_property_any_csv_log_loads_or_is_one_line_without_its_content(
    tmp_path: Path, text: str, columns: dict[str, str] | None
) -> None:
    path = tmp_path / "log.csv"
    path.write_bytes(text.encode("utf-8", "surrogatepass"))
    secret = None if columns and SECRET in columns.values() else SECRET  # the user typed it
    result = one_line_refusal(lambda: read_log(path, columns, min_rows=2), secret=secret)
    if not isinstance(result, ScanvibError):
        assert result.n >= 2 and all(v.size == result.n for v in (result.u, result.head_acc))
    elif secret is not None:
        assert "\x1b" not in str(result)  # a header name with ESC is shown escaped, if at all


@pytest.mark.parametrize(
    ("cell", "python_takes_it"),
    [("1_000", True), ("٣", True), ("１", True), ("\u00a01", True), ("1\u20030", False),
     ("0x10", False), ("1__0", False), ("\ufeff1", False), ("0b1", False), ("1e", False),
     ("e1", False), ("- 1", False)],
)  # fmt: skip
def test_a_log_cell_is_a_plain_decimal_number_whatever_float_takes(
    tmp_path: Path, cell: str, python_takes_it: bool
) -> None:
    try:  # the oracle of the difference: what Python itself would read as a number
        float(cell)
        taken = True
    except ValueError:
        taken = False
    assert taken is python_takes_it
    lines = ["t,u,drive_vel,drive_acc,head_acc"] + [f"{i / 1000},0,0,0,0" for i in range(4)]
    lines[3] = f"0.002,{cell},0,0,0"
    path = tmp_path / "log.csv"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    result = one_line_refusal(lambda: read_log(path, min_rows=2))
    assert isinstance(result, ScanvibError)
    assert f"log {str(path)!r}: row 3, column 'u' is not a number" in str(result)

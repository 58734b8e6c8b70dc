"""What scanvib.io.files writes: JSON (NaN as null), full-precision CSV, sidecars, provenance."""

from __future__ import annotations

import json
import math
import os
import stat
from pathlib import Path

import numpy as np
import pytest

from scanvib.config.effect import inert_keys
from scanvib.config.params import PRESETS
from scanvib.io import files
from scanvib.io.files import csv_text, json_safe, provenance, sidecar_path, write_csv, write_json
from scanvib.version import __version__


@pytest.fixture(autouse=True)
def _fresh() -> None:
    files.reset()
    yield
    files.reset()


def test_json_safe_turns_non_finite_floats_into_none_and_numpy_into_python() -> None:
    data = {
        1: np.float64(np.nan),
        "inf": -math.inf,
        "arr": np.array([[1.5, np.inf], [np.nan, 2.0]]),
        "tuple": (np.int64(3), np.bool_(True), "text", None),
        "nested": [{"x": np.float32(0.5)}, math.nan],
        "int": 7,
    }
    safe = json_safe(data)
    assert safe == {
        "1": None,
        "inf": None,
        "arr": [[1.5, None], [None, 2.0]],
        "tuple": [3, True, "text", None],
        "nested": [{"x": 0.5}, None],
        "int": 7,
    }
    assert type(safe["tuple"][0]) is int and type(safe["tuple"][1]) is bool
    assert type(safe["nested"][0]["x"]) is float
    json.dumps(safe, allow_nan=False)  # strict JSON


def test_write_json_is_indented_strict_json_ending_in_a_newline(tmp_path: Path) -> None:
    path = write_json(tmp_path / "out" / "r.json", {"a": [1.0, math.nan], "b": {"c": np.int8(2)}})
    assert path == tmp_path / "out" / "r.json"
    text = path.read_text(encoding="utf-8")
    assert text == json.dumps({"a": [1.0, None], "b": {"c": 2}}, indent=2) + "\n"
    assert json.loads(text) == {"a": [1.0, None], "b": {"c": 2}}


def test_csv_text_keeps_every_digit_under_one_header() -> None:
    rng = np.random.default_rng(3)
    data = np.column_stack([rng.normal(size=5) * 1e-7, rng.normal(size=5) * 1e9, np.arange(5.0)])
    text = csv_text(("t", "x", "k"), data)
    lines = text.splitlines()
    assert lines[0] == "t,x,k" and len(lines) == 6 and text.endswith("\n")
    back = np.array([[float(c) for c in line.split(",")] for line in lines[1:]])
    np.testing.assert_array_equal(back, data)  # exact: no digit lost
    assert lines[1].split(",")[2] == "0"  # no needless zeros, no exponent for integers
    for line, row in zip(lines[1:], data, strict=True):  # C's %.17g: 17 digits, a small "e"
        assert line == ",".join(f"{v:.17g}" for v in row)


def test_write_csv_writes_the_csv_text_with_the_usual_mode(tmp_path: Path) -> None:
    data = np.array([[0.1, 1.0 / 3.0], [2.0, -5e-300]])
    path = write_csv(tmp_path / "run.csv", ["t", "u"], data)
    assert path == tmp_path / "run.csv"
    assert path.read_text(encoding="utf-8") == csv_text(["t", "u"], data)
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask


def test_the_sidecar_of_a_file_is_its_json_twin() -> None:
    assert sidecar_path("out/run.csv") == Path("out/run.json")
    assert sidecar_path(Path("a.b.csv")) == Path("a.b.json")
    assert sidecar_path("noext") == Path("noext.json")


def test_provenance_records_the_version_and_only_the_parameters_that_took_effect() -> None:
    config = PRESETS["paper"]
    record = provenance(config, run="r1", seed=3)
    assert record["scanvib_version"] == __version__
    assert (record["run"], record["seed"]) == ("r1", 3)
    assert set(record) == {"scanvib_version", "parameters", "run", "seed"}
    full = config.to_dict()
    inert = inert_keys(config)
    assert inert, "the paper preset has fields that take no effect"
    kept = {f"{s}.{k}" for s, entries in record["parameters"].items() for k in entries}
    every = {f"{s}.{k}" for s, entries in full.items() for k in entries}
    assert kept == every - set(inert)
    for key in kept:
        section, name = key.split(".", 1)
        assert record["parameters"][section][name] == full[section][name]

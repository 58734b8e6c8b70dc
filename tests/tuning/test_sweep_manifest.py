"""The sweep manifest: read within limits, every field checked (scanvib.tuning.sweep_manifest)."""

from __future__ import annotations

import hashlib
import io
import json
import os
import signal
from pathlib import Path
from typing import Any

import pytest

from scanvib.errors import OutputError
from scanvib.tuning.sweep_manifest import (
    HashingWriter,
    manifest_problem,
    output_problem,
    read_manifest,
)

GOOD: dict[str, Any] = {
    "kind": "scanvib sweep",
    "complete": True,
    "definition": {"chunk_size": 2},
    "columns": ["controller.beta", "vib_rms"],
    "n_chunks": 1,
    "diverged": 0,
    "data": "s.csv",
    "output": {"bytes": 10, "rows": 2, "sha256": "0" * 64},
}


@pytest.mark.parametrize(
    ("manifest", "words"),
    [
        ({"definition": None}, "field 'kind' is missing"),
        ({**GOOD, "definition": None}, "field 'definition' is null, not an object"),
        ({**GOOD, "definition": [1]}, "field 'definition' is a list, not an object"),
        ({**GOOD, "complete": "yes"}, "field 'complete' is a string, not true or false"),
        ({**GOOD, "n_chunks": 1.5}, "field 'n_chunks' is a number, not an integer"),
        ({**GOOD, "n_chunks": True}, "field 'n_chunks' is true or false, not an integer"),
        ({**GOOD, "diverged": "0"}, "field 'diverged' is a string, not an integer or null"),
        ({**GOOD, "kind": "other"}, "field 'kind' is not 'scanvib sweep'"),
        ({**GOOD, "columns": [1]}, "field 'columns' holds a value that is not a string"),
        ({**GOOD, "output": None}, "fields 'complete' and 'output' disagree"),
        ({**GOOD, "complete": False}, "fields 'complete' and 'output' disagree"),
        ({**GOOD, "output": {"bytes": 10, "rows": 2}}, "output.sha256 is not a SHA-256"),
        ({**GOOD, "output": {**GOOD["output"], "bytes": -1}}, "output.bytes is not a count"),
        ({**GOOD, "output": {**GOOD["output"], "rows": "2"}}, "output.rows is not a count"),
        ([GOOD], "it is a list, not an object"),
        (None, "it is null, not an object"),
        (3, "it is an integer, not an object"),
    ],
)
def test_every_field_is_checked(manifest: Any, words: str) -> None:
    problem = manifest_problem(manifest)
    assert problem is not None and problem.startswith(("its ", "it ")) and words in problem


def test_a_manifest_with_every_field_passes() -> None:
    assert manifest_problem(GOOD) is None
    assert manifest_problem({**GOOD, "complete": False, "output": None, "diverged": None}) is None


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "s.json"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ('{"definition": null}', "is not a scanvib sweep manifest: its field 'kind' is missing"),
        ('{"definition": ' + "[" * 3000 + "]" * 3000 + "}", "nests values more than 32 deep"),
        ('{"definition": ' + "9" * 5000 + "}", "holds an integer of more than 20 digits"),
        ('{"n_chunks": ' + "9" * 30 + "}", "holds an integer of 30 digits"),
        ("{", "is not valid JSON"),
        ("", "is not valid JSON"),
    ],
    ids=["null-definition", "3000-deep", "5000-digits", "30-digits", "truncated", "empty"],
)
def test_a_manifest_that_is_not_one_is_one_refusal(tmp_path: Path, text: str, words: str) -> None:
    path, out = write(tmp_path, text), tmp_path / "s.csv"
    with pytest.raises(OutputError) as caught:
        read_manifest(path, out, 1 << 20)
    message = str(caught.value)
    assert message.startswith(f"sweep manifest {str(path)!r} ") and words in message, message
    assert message.endswith(f"; move it away, or choose another output than {str(out)!r}")
    assert "\n" not in message


def test_a_manifest_larger_than_its_limit_is_refused_by_size(tmp_path: Path) -> None:
    path = write(tmp_path, json.dumps({**GOOD, "pad": "x" * 5000}))
    with pytest.raises(OutputError, match=r"is larger than 4096 bytes"):
        read_manifest(path, tmp_path / "s.csv", 4096)


def test_a_fifo_manifest_is_refused_without_blocking(tmp_path: Path) -> None:
    path = tmp_path / "s.json"
    os.mkfifo(path)

    def hang(signum: int, frame: Any) -> None:
        raise TimeoutError("the manifest read blocked on a FIFO")

    previous = signal.signal(signal.SIGALRM, hang)
    signal.setitimer(signal.ITIMER_REAL, 5.0)
    try:
        with pytest.raises(OutputError, match=r"is a FIFO \(named pipe\); allowed: a JSON file"):
            read_manifest(path, tmp_path / "s.csv", 1 << 20)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def test_a_good_manifest_is_read(tmp_path: Path) -> None:
    assert read_manifest(write(tmp_path, json.dumps(GOOD)), tmp_path / "s.csv", 1 << 20) == GOOD


def test_the_output_verifies_only_as_written(tmp_path: Path) -> None:
    out = tmp_path / "s.csv"
    out.write_bytes(b"a,b\n1,2\n")
    record = {"bytes": 8, "rows": 1, "sha256": hashlib.sha256(b"a,b\n1,2\n").hexdigest()}
    assert output_problem(out, record) is None
    out.write_bytes(b"a,b\n1,3\n")  # the same size
    assert output_problem(out, record) == (
        "its content is not what the sweep wrote (its SHA-256 differs)"
    )
    out.write_bytes(b"a,b\n1,2\n3,4\n")
    assert output_problem(out, record) == "it holds 12 bytes, not the 8 the sweep wrote"
    out.unlink()
    out.mkdir()
    assert "is a folder" in str(output_problem(out, {**record, "bytes": out.stat().st_size}))


def test_hashing_writer_hashes_and_counts_what_reaches_the_file() -> None:
    sink = io.BytesIO()
    writer = HashingWriter(sink)
    writer.write(b"abc")
    writer.write(memoryview(b"def"))
    assert sink.getvalue() == b"abcdef" and writer.tell() == 6
    assert writer.record(1) == {
        "bytes": 6,
        "rows": 1,
        "sha256": hashlib.sha256(b"abcdef").hexdigest(),
    }

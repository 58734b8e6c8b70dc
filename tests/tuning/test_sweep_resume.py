"""Resume that proves what it keeps (issue 23, class 6; the sweep manifest of classes 2 and 3).

Each reproduction of the issue runs ``scanvib sweep`` in-process through the
hostile-input harness (:func:`test_hostile.refused`): exit 2, one line naming
the file, no traceback, and every file of the working folder byte-identical
afterwards (nothing removed, nothing written, no link followed).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path
from typing import Any

import pytest

import test_hostile
from scanvib.errors import OutputError
from scanvib.tuning.sweep import SweepRunner
from test_hostile import Cli, refused, succeeded

#: The hostile-input harness's in-process runner in a fresh working folder (a fixture).
cli = test_hostile.cli

FAST = ("--duration", "0.3", "--dt", "5e-4", "--set", "simulation.window_start=0.1")
GRID = ("--grid", "controller.beta=5,10,20", "--chunk-size", "1")
#: Three runs, one per chunk.
SWEEP = ("sweep", *FAST, *GRID)


def interrupted(cli: Cli, monkeypatch: pytest.MonkeyPatch, *argv: str, after: int = 2) -> None:
    """Run a sweep and press Ctrl-C once ``after`` chunk files are written."""
    real = SweepRunner.run

    def run(self, executor=None, *, progress=None, on_chunk=None):  # type: ignore[no-untyped-def]
        seen: list[int] = []

        def hook(k: int) -> None:
            seen.append(k)
            if len(seen) == after:
                raise KeyboardInterrupt

        return real(self, executor, progress=progress, on_chunk=hook)

    with monkeypatch.context() as patch:
        patch.setattr(SweepRunner, "run", run)
        res = cli.run(*argv)
    assert res.code == 130, res


def canonical_digest(definition: dict[str, Any]) -> str:
    return hashlib.sha256(
        json.dumps(definition, sort_keys=True, separators=(",", ":")).encode()
    ).hexdigest()


# --- what an honest sweep writes ---------------------------------------------------------------


def test_each_chunk_carries_the_sweeps_identity_and_its_rows_checksum(
    cli: Cli, monkeypatch: pytest.MonkeyPatch
) -> None:
    interrupted(cli, monkeypatch, *SWEEP, "--out", "s.csv")
    manifest = json.loads((cli.root / "s.json").read_text())
    assert manifest["complete"] is False and manifest["output"] is None
    sweep = canonical_digest(manifest["definition"])
    for k in (0, 1):
        head, _, rows = (cli.root / f"s.csv.parts/chunk-{k:07d}.csv").read_bytes().partition(b"\n")
        digest = hashlib.sha256(rows).hexdigest()
        assert head.decode() == f"# scanvib-sweep 1 sweep={sweep} chunk={k} rows=1 sha256={digest}"
    res = succeeded(cli, *SWEEP, "--out", "s.csv")
    assert "2 chunks resumed" in res.out
    # The final table has no trace of the chunk lines, and its manifest its checksum.
    table = (cli.root / "s.csv").read_bytes()
    assert b"#" not in table and table.count(b"\n") == 4
    manifest = json.loads((cli.root / "s.json").read_text())
    assert manifest["complete"] is True
    assert manifest["output"] == {
        "bytes": len(table),
        "rows": 3,
        "sha256": hashlib.sha256(table).hexdigest(),
    }
    assert sorted(os.listdir(cli.root)) == ["s.csv", "s.json"]


def test_an_honest_interruption_resumes_to_the_uninterrupted_table(
    cli: Cli, monkeypatch: pytest.MonkeyPatch
) -> None:
    succeeded(cli, *SWEEP, "--out", "whole.csv")
    interrupted(cli, monkeypatch, *SWEEP, "--out", "s.csv", after=1)
    # a killed write of chunk 1 leaves a hidden temporary file (the atomic writer's name)
    stale = cli.root / "s.csv.parts" / ".chunk-0000001.csv.999999.abcd1234.tmp"
    stale.write_bytes(b"half a row")
    res = succeeded(cli, *SWEEP, "--out", "s.csv")
    assert "1 chunks resumed" in res.out
    assert (cli.root / "s.csv").read_bytes() == (cli.root / "whole.csv").read_bytes()
    assert sorted(os.listdir(cli.root)) == ["s.csv", "s.json", "whole.csv", "whole.json"]
    again = succeeded(cli, *SWEEP, "--out", "s.csv")
    assert "already complete (3 runs)" in again.out


# --- class 6: chunks the sweep did not write ---------------------------------------------------


def test_a_garbled_row_in_a_chunk_is_refused(cli: Cli, monkeypatch: pytest.MonkeyPatch) -> None:
    interrupted(cli, monkeypatch, *SWEEP, "--out", "s.csv")
    chunk = cli.root / "s.csv.parts" / "chunk-0000000.csv"
    head, _, row = chunk.read_bytes().partition(b"\n")
    cells = row.split(b",")
    cells[1] = b"0.123456789"  # vib_rms of the run, garbled; the header line kept
    chunk.write_bytes(head + b"\n" + b",".join(cells))
    refused(cli, *SWEEP, "--out", "s.csv", fields=("s.csv.parts/chunk-0000000.csv", "damaged"))
    chunk.unlink()  # as the message says: the sweep computes it again
    succeeded(cli, *SWEEP, "--out", "s.csv")
    assert b"0.123456789" not in (cli.root / "s.csv").read_bytes()


def test_a_chunk_copied_from_another_sweep_is_refused(
    cli: Cli, monkeypatch: pytest.MonkeyPatch
) -> None:
    other = ("sweep", *FAST, "--grid", "controller.beta=6,11,21", "--chunk-size", "1")
    interrupted(cli, monkeypatch, *other, "--out", "other.csv")
    interrupted(cli, monkeypatch, *SWEEP, "--out", "s.csv")
    # the same chunk size and line count: chunk 1 of the other sweep in the place of our chunk 2
    shutil.copy(
        cli.root / "other.csv.parts/chunk-0000001.csv", cli.root / "s.csv.parts/chunk-0000002.csv"
    )
    refused(cli, *SWEEP, "--out", "s.csv", fields=("chunk-0000002.csv'", "another sweep"))


def test_a_chunk_linked_to_a_user_file_is_refused_and_the_file_kept(
    cli: Cli, monkeypatch: pytest.MonkeyPatch
) -> None:
    interrupted(cli, monkeypatch, *SWEEP, "--out", "s.csv")
    precious = cli.root / "precious.csv"
    precious.write_text("my one line\n")  # the line count of chunk 2
    link = cli.root / "s.csv.parts" / "chunk-0000002.csv"
    link.symlink_to("../precious.csv")
    refused(cli, *SWEEP, "--out", "s.csv", fields=("chunk-0000002.csv", "symbolic link"))
    link.unlink()
    succeeded(cli, *SWEEP, "--out", "s.csv")
    assert precious.read_text() == "my one line\n"
    assert sorted(os.listdir(cli.root)) == ["precious.csv", "s.csv", "s.json"]


@pytest.mark.parametrize(
    ("make", "words"),
    [
        (lambda parts: (parts / "notes.txt").write_text("mine\n"), "notes.txt"),
        (lambda parts: (parts / "old").mkdir(), "is a folder"),
        (lambda parts: (parts / "chunk-0000009.csv").write_text("x\n"), "3 chunk files"),
    ],
    ids=["unknown-file", "folder", "index-beyond"],
)
def test_anything_else_in_the_parts_folder_is_refused_before_any_work(
    cli: Cli,
    monkeypatch: pytest.MonkeyPatch,
    make,
    words: str,  # type: ignore[no-untyped-def]
) -> None:
    interrupted(cli, monkeypatch, *SWEEP, "--out", "s.csv")
    make(cli.root / "s.csv.parts")
    computed: list[int] = []
    import scanvib.tuning.sweep as sweep_module

    real = sweep_module.compute_chunk
    monkeypatch.setattr(
        sweep_module, "compute_chunk", lambda *a, **k: computed.append(1) or real(*a, **k)
    )
    refused(cli, *SWEEP, "--out", "s.csv", fields=("s.csv.parts/", words, "remove it"))
    assert computed == []


def lstat_entries(folder: Path) -> list[tuple[str, int, int]]:
    """Name, inode and mode of each entry (no file opened: a FIFO would block a reader)."""
    return sorted((p.name, p.lstat().st_ino, p.lstat().st_mode) for p in folder.iterdir())


def test_a_fifo_in_the_parts_folder_is_refused_without_opening_it(
    cli: Cli, monkeypatch: pytest.MonkeyPatch, tmp_path_factory: pytest.TempPathFactory
) -> None:
    away = tmp_path_factory.mktemp("away")  # the working folder's snapshot would open a FIFO
    out = str(away / "s.csv")
    interrupted(cli, monkeypatch, *SWEEP, "--out", out)
    os.mkfifo(away / "s.csv.parts" / "chunk-0000002.csv")
    before = lstat_entries(away / "s.csv.parts"), lstat_entries(away)
    res = refused(cli, *SWEEP, "--out", out, fields=("chunk-0000002.csv", "is a FIFO"),
                  within=10.0, timeout=30.0)  # fmt: skip
    assert "remove it" in res.message
    assert (lstat_entries(away / "s.csv.parts"), lstat_entries(away)) == before


def test_a_parts_folder_that_is_a_link_is_refused(
    cli: Cli, monkeypatch: pytest.MonkeyPatch
) -> None:
    interrupted(cli, monkeypatch, *SWEEP, "--out", "s.csv")
    os.replace(cli.root / "s.csv.parts", cli.root / "elsewhere")
    (cli.root / "s.csv.parts").symlink_to("elsewhere")
    refused(cli, *SWEEP, "--out", "s.csv", fields=("s.csv.parts", "symbolic link"))


@pytest.mark.parametrize("how", ["forged-value", "other-sweep"])
def test_a_parquet_chunk_it_did_not_write_is_refused(
    cli: Cli, monkeypatch: pytest.MonkeyPatch, how: str
) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    interrupted(cli, monkeypatch, *SWEEP, "--out", "s.parquet")
    chunk = cli.root / "s.parquet.parts" / "chunk-0000001.parquet"
    if how == "forged-value":  # its identity kept, one value changed
        table = pq.read_table(chunk)
        index = table.schema.get_field_index("vib_rms")
        forged = table.set_column(index, "vib_rms", pa.array([0.5]))
        pq.write_table(forged.replace_schema_metadata(table.schema.metadata), chunk)
        words = "damaged"
    else:
        other = ("sweep", *FAST, "--grid", "controller.beta=6,11,21", "--chunk-size", "1")
        interrupted(cli, monkeypatch, *other, "--out", "o.parquet")
        shutil.copy(cli.root / "o.parquet.parts" / "chunk-0000001.parquet", chunk)
        words = "another sweep"
    refused(cli, *SWEEP, "--out", "s.parquet", fields=("chunk-0000001.parquet", words))


# --- class 6: a finished table replaced ----------------------------------------------------------


@pytest.mark.parametrize("same_size", [False, True], ids=["same-rows", "same-bytes"])
def test_a_replaced_table_is_not_already_complete(cli: Cli, same_size: bool) -> None:
    succeeded(cli, *SWEEP, "--out", "s.csv")
    table = cli.root / "s.csv"
    honest = table.read_bytes()
    if same_size:  # two digits of a metric swapped: same size, same rows, other content
        at = honest.index(b"\n") + honest[honest.index(b"\n") :].index(b"0.") + 2
        forged = honest[:at] + honest[at + 1 : at + 2] + honest[at : at + 1] + honest[at + 2 :]
        assert forged != honest and len(forged) == len(honest)
    else:
        forged = b"a,b\n1,2\n3,4\n5,6\n"  # any CSV of the right length
    table.write_bytes(forged)
    res = refused(cli, *SWEEP, "--out", "s.csv", fields=("'s.csv'", "'s.json'", "changed"))
    assert "already complete" not in res.out
    os.replace(table, cli.root / "mine.csv")  # moved away, as the message says: computed again
    succeeded(cli, *SWEEP, "--out", "s.csv")
    assert table.read_bytes() == honest


# --- classes 2 and 3: the manifest ----------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ('{"definition": null}', "is not a scanvib sweep manifest"),
        ("[" * 3000 + "]" * 3000, "nests values more than 32 deep"),
        ('{"definition": ' + "9" * 5000 + "}", "more than 20 digits"),
        ('{"definition": {}, "kind": "scanvib sweep"', "is not valid JSON"),
    ],
    ids=["null-definition", "3000-deep", "5000-digits", "truncated"],
)
def test_a_manifest_that_is_not_one_is_refused(cli: Cli, text: str, words: str) -> None:
    (cli.root / "s.json").write_text(text)
    refused(cli, *SWEEP, "--out", "s.csv", fields=("s.json", words), within=10.0)


def test_a_manifest_with_a_null_field_among_the_others_is_refused(
    cli: Cli, monkeypatch: pytest.MonkeyPatch
) -> None:
    interrupted(cli, monkeypatch, *SWEEP, "--out", "s.csv")
    manifest = json.loads((cli.root / "s.json").read_text())
    (cli.root / "s.json").write_text(json.dumps({**manifest, "definition": None}))
    refused(cli, *SWEEP, "--out", "s.csv", fields=("s.json", "'definition' is null"))


def test_a_manifest_that_is_a_fifo_is_refused_at_once(
    cli: Cli, tmp_path_factory: pytest.TempPathFactory
) -> None:
    away = tmp_path_factory.mktemp("away")  # the working folder's snapshot would open a FIFO
    os.mkfifo(away / "s.json")
    before = lstat_entries(away)
    out = str(away / "s.csv")
    refused(cli, *SWEEP, "--out", out, fields=("s.json", "FIFO"), within=10.0, timeout=30.0)
    assert lstat_entries(away) == before


def test_the_library_refuses_a_fifo_manifest_without_blocking(paper: Any, tmp_path: Path) -> None:
    import signal

    from scanvib.cli.parsing import parse_grid
    from scanvib.tuning.sweep import run_sweep

    os.mkfifo(tmp_path / "s.json")

    def hang(signum: int, frame: Any) -> None:
        raise TimeoutError("the sweep blocked on its FIFO manifest")

    previous = signal.signal(signal.SIGALRM, hang)
    signal.setitimer(signal.ITIMER_REAL, 20.0)
    try:
        with pytest.raises(OutputError, match=r"s\.json' is a FIFO"):
            run_sweep(paper, tmp_path / "s.csv", grid=parse_grid(["controller.beta=5,10"]))
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    assert sorted(os.listdir(tmp_path)) == ["s.json"]

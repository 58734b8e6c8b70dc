"""The sweep's chunk files prove which sweep wrote them (scanvib.tuning.sweep_parts)."""

from __future__ import annotations

import hashlib
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from scanvib.errors import OutputError
from scanvib.tuning.sweep_parts import Parts, sweep_digest, table_digest

COLUMNS = ["controller.beta", "vib_rms", "diverged_at", "failure"]
KINDS = {"controller.beta": "float", "failure": "text"}
DEFINITION = {"scanvib_version": "1.0", "grid": [[5.0, 10.0, 20.0]], "chunk_size": 2,
              "format": "csv"}  # fmt: skip


def chunk(betas: list[float], seed: int = 0) -> dict[str, object]:
    rng = np.random.default_rng(seed)
    n = len(betas)
    return {
        "controller.beta": list(betas),
        "vib_rms": rng.random(n),
        "diverged_at": np.full(n, math.nan),
        "failure": ["" if i % 2 == 0 else "diverged, at t = 0.1 s" for i in range(n)],
    }


def parts(folder: Path, fmt: str = "csv", definition: dict | None = None) -> Parts:
    definition = {**DEFINITION, "format": fmt, **(definition or {})}
    return Parts(folder, fmt, sweep_digest(definition), COLUMNS, KINDS, 2, 3)


def test_a_csv_chunk_carries_its_identity_and_the_checksum_of_its_rows(tmp_path: Path) -> None:
    store = parts(tmp_path)
    store.write(1, chunk([20.0]))
    raw = (tmp_path / "chunk-0000001.csv").read_bytes()
    head, _, rows = raw.partition(b"\n")
    canonical = json.dumps({**DEFINITION}, sort_keys=True, separators=(",", ":"))
    want = (
        f"# scanvib-sweep 1 sweep={hashlib.sha256(canonical.encode()).hexdigest()} chunk=1 "
        f"rows=1 sha256={hashlib.sha256(rows).hexdigest()}"
    )
    assert head.decode() == want
    assert rows.decode().startswith("20.0,") and rows.count(b"\n") == 1
    assert store.load(1) == rows


@pytest.mark.parametrize(
    "other",
    [{"scanvib_version": "1.1"}, {"chunk_size": 3}, {"grid": [[5.0, 10.0, 21.0]]}],
    ids=["version", "chunk-size", "definition"],
)
def test_a_chunk_of_another_sweep_is_refused(tmp_path: Path, other: dict) -> None:
    parts(tmp_path, definition=other).write(0, chunk([5.0, 10.0]))
    with pytest.raises(OutputError, match=r"chunk-0000000\.csv' .* belongs to another sweep"):
        parts(tmp_path).load(0)


def test_the_format_is_part_of_the_identity() -> None:
    assert sweep_digest({**DEFINITION, "format": "csv"}) != sweep_digest(
        {**DEFINITION, "format": "parquet"}
    )


def test_a_chunk_under_another_index_is_refused(tmp_path: Path) -> None:
    store = parts(tmp_path)
    store.write(0, chunk([5.0, 10.0]))
    os.replace(tmp_path / "chunk-0000000.csv", tmp_path / "chunk-0000001.csv")
    with pytest.raises(OutputError, match="holds chunk 0 of this sweep, not chunk 1"):
        store.load(1)


@pytest.mark.parametrize(
    "garble",
    [
        lambda raw: raw.replace(b"10.0,", b"11.0,", 1),  # one cell of a row, same length
        lambda raw: raw[: raw.rindex(b"\n", 0, len(raw) - 1) + 1],  # the last row lost
        lambda raw: raw + b"10.0,1,nan,\n",  # a row appended
    ],
    ids=["cell", "lost-row", "extra-row"],
)
def test_a_garbled_csv_chunk_is_damaged(tmp_path: Path, garble) -> None:  # type: ignore[no-untyped-def]
    store = parts(tmp_path)
    store.write(0, chunk([5.0, 10.0]))
    path = tmp_path / "chunk-0000000.csv"
    path.write_bytes(garble(path.read_bytes()))
    with pytest.raises(OutputError, match="is damaged: its rows do not match the checksum"):
        store.load(0)


def test_a_forged_row_count_is_damaged(tmp_path: Path) -> None:
    store = parts(tmp_path)
    store.write(0, chunk([5.0, 10.0]))
    path = tmp_path / "chunk-0000000.csv"
    path.write_bytes(path.read_bytes().replace(b" rows=2 ", b" rows=3 ", 1))
    with pytest.raises(OutputError, match="says it holds 3 rows, chunk 0 has 2"):
        store.load(0)


@pytest.mark.parametrize(
    "content",
    [b"5.0,0.1,nan,\n10.0,0.2,nan,\n", b"", b"# scanvib-sweep 1 sweep=x\n", b"\x00" * 10],
    ids=["rows-without-header", "empty", "bad-header", "binary"],
)
def test_a_chunk_the_sweep_did_not_write_is_refused(tmp_path: Path, content: bytes) -> None:
    (tmp_path / "chunk-0000000.csv").write_bytes(content)
    with pytest.raises(OutputError, match="line of a chunk the sweep wrote; remove it"):
        parts(tmp_path).load(0)


def test_a_chunk_too_large_is_refused_before_it_is_read(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "chunk-0000000.csv"
    path.write_bytes(b"x" * 400_000)
    read = []
    monkeypatch.setattr(os, "read", lambda *a: read.append(a) or b"")
    with pytest.raises(OutputError, match=r"is larger than \d+ bytes \(400000\)"):
        parts(tmp_path).load(0)
    assert read == []


def test_a_parquet_chunk_carries_its_identity(tmp_path: Path) -> None:
    import pyarrow.parquet as pq

    store = parts(tmp_path, "parquet")
    data = chunk([5.0, 10.0])
    store.write(0, data)
    table = pq.read_table(tmp_path / "chunk-0000000.parquet")
    identity = json.loads(table.schema.metadata[b"scanvib-sweep"])
    assert identity["sweep"] == sweep_digest({**DEFINITION, "format": "parquet"})
    assert (identity["chunk"], identity["rows"]) == (0, 2)
    loaded = store.load(0)
    assert loaded.schema.metadata is None
    assert loaded.column("vib_rms").to_pylist() == list(data["vib_rms"])  # type: ignore[arg-type]
    assert identity["sha256"] == table_digest(loaded)


def test_a_parquet_chunk_with_a_changed_value_is_damaged(tmp_path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    store = parts(tmp_path, "parquet")
    store.write(0, chunk([5.0, 10.0]))
    path = tmp_path / "chunk-0000000.parquet"
    table = pq.read_table(path)  # its identity kept, one value changed
    index = table.schema.get_field_index("vib_rms")
    forged = table.set_column(index, "vib_rms", pa.array([0.5, 0.25]))
    pq.write_table(forged.replace_schema_metadata(table.schema.metadata), path)
    with pytest.raises(OutputError, match="is damaged"):
        store.load(0)


@pytest.mark.parametrize("content", [b"PAR1 not really", b""], ids=["garbage", "empty"])
def test_a_parquet_file_that_is_no_chunk_is_refused(tmp_path: Path, content: bytes) -> None:
    (tmp_path / "chunk-0000000.parquet").write_bytes(content)
    with pytest.raises(OutputError, match="is not a readable Parquet file"):
        parts(tmp_path, "parquet").load(0)


def test_a_parquet_file_without_identity_is_refused(tmp_path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.table({"a": [1.0]}), tmp_path / "chunk-0000000.parquet")
    with pytest.raises(OutputError, match="has no scanvib-sweep identity"):
        parts(tmp_path, "parquet").load(0)


def test_table_digest_sees_every_value_and_not_the_layout() -> None:
    import pyarrow as pa

    one = pa.table({"x": [1.0, math.nan], "s": ["a", "b"]})
    chunked = pa.Table.from_batches(one.to_batches(max_chunksize=1))
    assert table_digest(one) == table_digest(chunked)
    assert table_digest(one) != table_digest(pa.table({"x": [1.0, 2.0], "s": ["a", "b"]}))
    assert table_digest(one) != table_digest(pa.table({"x": [1.0, math.nan], "s": ["a", "c"]}))
    assert table_digest(one) != table_digest(pa.table({"x": [1.0, math.nan], "s": ["ab", ""]}))
    negative_nan = pa.table({"x": [1.0, -math.nan], "s": ["a", "b"]})
    assert table_digest(one) == table_digest(negative_nan)
    assert table_digest(pa.table({"x": [1.0, None]})) is None


def test_scan_keeps_verified_chunks_and_temporaries(tmp_path: Path) -> None:
    store = parts(tmp_path)
    store.write(0, chunk([5.0, 10.0]))
    (tmp_path / ".chunk-0000001.csv.4242.abcd1234.tmp").write_bytes(b"half a row")
    assert store.scan() == {0}
    assert parts(tmp_path / "absent").scan() == set()


@pytest.mark.parametrize(
    ("make", "words"),
    [
        (lambda p: (p / "notes.txt").write_text("mine\n"), "notes.txt' in the sweep's parts"),
        (lambda p: (p / "chunk-0000001.csv").mkdir(), "is a folder, not a chunk"),
        (lambda p: os.mkfifo(p / "chunk-0000001.csv"), "is a FIFO (named pipe), not a chunk"),
        (lambda p: (p / "chunk-0000002.csv").write_text(""), "not one of this sweep's 2 chunk"),
        (lambda p: (p / "chunk-00000001.csv").write_text(""), "not one of this sweep's 2 chunk"),
        (lambda p: (p / "chunk-0000001.parquet").write_text(""), "not a file the sweep writes"),
        (lambda p: (p / ".chunk-0000001.csv.42.abcd1234.tmp").symlink_to("x"), "symbolic link"),
    ],
    ids=["unknown", "folder", "fifo", "index-beyond", "other-spelling", "other-format", "link"],
)
def test_scan_refuses_anything_else_and_removes_nothing(tmp_path: Path, make, words) -> None:  # type: ignore[no-untyped-def]
    store = parts(tmp_path)
    store.write(0, chunk([5.0, 10.0]))
    make(tmp_path)
    before = sorted(os.listdir(tmp_path))
    with pytest.raises(OutputError, match="; remove ") as caught:
        parts(tmp_path).scan()
    assert words in str(caught.value) and "\n" not in str(caught.value)
    assert sorted(os.listdir(tmp_path)) == before


def test_a_chunk_that_is_a_link_is_refused_even_to_a_true_chunk(tmp_path: Path) -> None:
    elsewhere = tmp_path / "elsewhere"
    parts(elsewhere).write(1, chunk([20.0]))
    folder = tmp_path / "parts"
    folder.mkdir()
    (folder / "chunk-0000001.csv").symlink_to(elsewhere / "chunk-0000001.csv")
    with pytest.raises(OutputError, match="is a symbolic link, not a chunk the sweep wrote"):
        parts(folder).scan()


def test_a_parts_folder_that_is_a_link_or_a_file_is_refused(tmp_path: Path) -> None:
    (tmp_path / "real").mkdir()
    (tmp_path / "link").symlink_to(tmp_path / "real")
    with pytest.raises(OutputError, match=r"parts folder '.*/link' is a symbolic link"):
        parts(tmp_path / "link").scan()
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match=r"parts folder '.*/file' is a file"):
        parts(tmp_path / "file").scan()


def test_clean_removes_only_what_the_sweep_wrote_and_never_follows_a_link(tmp_path: Path) -> None:
    folder = tmp_path / "parts"
    store = parts(folder)
    store.write(0, chunk([5.0, 10.0]))
    precious = tmp_path / "precious.csv"
    precious.write_text("5.0,1,nan,\n")
    (folder / "chunk-0000001.csv").symlink_to(precious)
    temp = folder / ".chunk-0000001.csv.4242.abcd1234.tmp"
    temp.write_bytes(b"half")
    (folder / "notes.txt").write_text("mine\n")
    parts(folder).clean()  # a fresh object: chunk 0 is removed because it verifies
    assert sorted(os.listdir(folder)) == ["chunk-0000001.csv", "notes.txt"]
    assert precious.read_text() == "5.0,1,nan,\n" and (folder / "chunk-0000001.csv").is_symlink()
    os.unlink(folder / "chunk-0000001.csv")
    (folder / "chunk-0000001.csv").write_text("a forged chunk\n")
    os.unlink(folder / "notes.txt")
    parts(folder).clean()  # a file under a chunk's name that does not verify stays
    assert os.listdir(folder) == ["chunk-0000001.csv"]
    os.unlink(folder / "chunk-0000001.csv")
    parts(folder).clean()
    assert not folder.exists()  # empty: removed

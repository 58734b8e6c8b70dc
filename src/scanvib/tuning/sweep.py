"""Running a sweep: chunked, resumable, streamed to CSV or Parquet.

Layout beside ``--out sweep.csv``:

``sweep.json``
    The manifest: the sweep definition (base configuration, varied keys and
    values, chunk size, format, the scanvib version), plus ``complete`` and,
    once complete, the size, row count and SHA-256 of the table
    (:mod:`scanvib.tuning.sweep_manifest`).
``sweep.csv.parts/chunk-0000000.csv`` ...
    One file per finished chunk, each written atomically (temporary file +
    rename), so a chunk file is either complete or absent. Each carries the
    sweep's identity and a checksum of its rows (:mod:`scanvib.tuning.sweep_parts`).

A rerun with the same ``--out`` reads the manifest (a regular file within
size, depth and number limits, every field checked); if the definition is the
same it verifies every file in the parts folder and computes only the missing
chunks, otherwise it refuses with a one-line error instead of mixing results.
Anything in the parts folder that is not a chunk of this sweep which verifies
(an unknown file, a link, a folder, a chunk of another sweep, a damaged chunk)
is refused with one line naming it, before any new work. When every chunk
exists, the chunks are verified again and concatenated in order into
``--out`` (atomically), the manifest is marked complete with the table's
checksum and the chunk files (and then the parts folder, if nothing else is in
it) are removed. The final file of a resumed sweep is therefore identical to
that of an uninterrupted one, and the reported number of runs is the number
of rows in the final file. A rerun of a complete sweep reports "already
complete" only if the table still has the recorded checksum; a table changed
since is refused.

``sweep.csv.lock``
    While a sweep runs, it holds an exclusive lock (``flock``) on this file,
    so a second sweep on the same ``--out`` is refused instead of mixing its
    chunks with the first one's. The lock dies with its process, so a file
    left by a killed sweep does not block the next one; it is removed when
    the sweep ends.

Before anything is built, the sweep's size is checked: the grid's axis
lengths (their product is the number of runs), the estimated compute time of
all runs and the memory of one chunk (:mod:`scanvib.sim.budget`), and the disk
space its table needs.

A run that fails (diverges, or is flagged as failed by the batch kernel) is a
row like any other, with NaN metrics, the time of the failure in
``diverged_at`` and the reason in ``failure`` (empty for a run that
finished); the report counts them.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from scanvib.config.effect import check_settings
from scanvib.errors import ConfigError, OutputError, ParameterError
from scanvib.io.files import atomic_open, check_file_target, sidecar_path, write_json
from scanvib.sim.budget import check_cost, format_bytes
from scanvib.sim.metrics import METRIC_NAMES
from scanvib.tuning.chunk import FAILURE_COLUMN, STATUS_COLUMN, compute_chunk
from scanvib.tuning.grid import BYTES_PER_CONFIG, Axis, Sweep
from scanvib.tuning.lock import lock_path, parts_dir, sweep_lock
from scanvib.tuning.sweep_manifest import (
    MANIFEST_KIND,
    HashingWriter,
    output_problem,
    read_manifest,
)
from scanvib.tuning.sweep_parts import Parts, sweep_digest
from scanvib.tuning.sweep_table import (
    BAR_FORMAT,
    CELL_BYTES,
    FORMATS,
    csv_rows,
    failed,
    sweep_bar,
)

__all__ = [
    "BAR_FORMAT",
    "CELL_BYTES",
    "FORMATS",
    "STUDY_SETS",
    "Executor",
    "SweepReport",
    "SweepRunner",
    "csv_rows",
    "failed",
    "run_sweep",
    "sweep_bar",
]

#: The config fields the sweep itself sets: none beyond the swept keys. Each run
#: is the base configuration with the grid's (or samples file's) keys; a key the
#: user both set and swept is refused by :func:`run_sweep` (``user_keys``).
STUDY_SETS: frozenset[str] = frozenset()

#: A chunk executor: takes (index, base, columns) tasks, yields (index, result).
Executor = Callable[[Iterable[tuple[int, Any, dict[str, list[Any]]]]], Iterator[tuple[int, Any]]]


@dataclass(frozen=True)
class SweepReport:
    """What a sweep did.

    ``n_runs`` is the number of rows in the final file (counted as it is written; for a
    sweep already complete, the count its manifest recorded with the file's checksum, which
    the file still has), ``n_chunks`` the chunks, ``computed`` and ``resumed`` those computed
    now and found finished (each verified), ``diverged`` the rows of failed runs (diverged
    or flagged, see the module docstring).
    """

    out: Path
    n_runs: int
    n_chunks: int
    computed: int
    resumed: int
    diverged: int
    already_complete: bool = False


class SweepRunner:
    """Runs a :class:`~scanvib.tuning.grid.Sweep` into ``out``; see the module docstring."""

    def __init__(self, sweep: Sweep, out: str | Path, chunk_size: int = 1000) -> None:
        self.sweep, self.out = sweep, Path(out)
        self.fmt = FORMATS.get(self.out.suffix.lower(), "")
        if not self.fmt:
            raise OutputError(f"--out {str(out)!r} must end in .csv or .parquet")
        if chunk_size < 1:
            raise ConfigError(f"--chunk-size {chunk_size} is out of range; allowed: >= 1")
        if self.fmt == "parquet":
            try:
                import pyarrow  # noqa: F401
            except ImportError:
                raise ConfigError(
                    "Parquet output needs pyarrow: pip install 'scanvib[parquet]'"
                ) from None
        self.chunk_size = chunk_size
        self.n_runs = len(sweep)
        self.n_chunks = -(-self.n_runs // chunk_size)
        self.columns = [*sweep.keys, *METRIC_NAMES, STATUS_COLUMN, FAILURE_COLUMN]
        self.kinds = {**sweep.kinds(), FAILURE_COLUMN: "text"}
        self.manifest_path = sidecar_path(self.out)
        self.parts = parts_dir(self.out)
        self.lock = lock_path(self.out)
        self.check_size()
        self.definition = {**sweep.definition(), "chunk_size": chunk_size, "format": self.fmt}
        self.chunks = Parts(
            self.parts, self.fmt, sweep_digest(self.definition), self.columns, self.kinds,
            chunk_size, self.n_runs,
        )  # fmt: skip
        #: Set by :meth:`check`: the chunks found finished (verified), and whether ``out``
        #: is the finished table its manifest recorded.
        self.done: set[int] = set()
        self.finished = False

    def check_size(self) -> None:
        """Refuse a chunk that would not fit in memory, or a table that would not fit on disk.

        A chunk holds one configuration and one row of results per run
        (:data:`scanvib.tuning.grid.BYTES_PER_CONFIG`); the table needs its chunks and
        the final file at once, about :data:`CELL_BYTES` a cell each.
        """
        per_chunk = min(self.chunk_size, self.n_runs)
        check_cost(
            f"chunk_size = {self.chunk_size} ({per_chunk} runs in memory at once)",
            nbytes=per_chunk * (BYTES_PER_CONFIG + CELL_BYTES * len(self.columns)),
            allowed="a smaller chunk_size",
        )
        need = 2.0 * self.n_runs * CELL_BYTES * len(self.columns)
        folder = self.out.parent if str(self.out.parent) else Path(".")
        while not folder.exists() and folder != folder.parent:
            folder = folder.parent
        try:
            free = float(shutil.disk_usage(folder).free)
        except OSError:  # pragma: no cover - the write check reports the folder
            return
        if need > free:
            raise ParameterError(
                f"the sweep table of {self.n_runs} runs is too large: with its chunks it needs "
                f"about {format_bytes(need)} of disk, over the {format_bytes(free)} free in "
                f"{str(folder)!r}; allowed: fewer runs, or a folder with more space"
            )

    def check(self) -> dict[str, Any] | None:
        """Check ``out``, its manifest and its parts folder before anything is written.

        Returns the stored manifest when this is a rerun of the same sweep, and
        sets :attr:`finished` (the manifest is complete and ``out`` verifies
        against it) or else :attr:`done` (the chunks found, each verified).

        Raises
        ------
        OutputError
            If ``out`` holds other results or no manifest vouches for it, if the
            manifest is unreadable or not one, if a complete ``out`` changed
            since, or if the parts folder holds anything but verified chunks.
        """
        check_file_target(self.out)
        self.done, self.finished = set(), False
        if not os.path.lexists(self.manifest_path):
            if os.path.lexists(self.out) or self.chunks.holds_anything():
                raise OutputError(
                    f"{str(self.out)!r} exists without its sweep manifest "
                    f"{str(self.manifest_path)!r}; refusing to overwrite it"
                )
            return None
        stored = read_manifest(self.manifest_path, self.out, self._manifest_limit())
        old = stored["definition"]
        if old != self.definition:
            differ = sorted(
                k for k in set(old) | set(self.definition) if old.get(k) != self.definition.get(k)
            )
            raise OutputError(
                f"{str(self.out)!r} holds a different sweep (differs in: {', '.join(differ)}); "
                f"use another --out, or delete it with {self.manifest_path.name} and "
                f"{self.parts.name}/ to start over"
            )
        if stored["complete"] and os.path.lexists(self.out):
            problem = output_problem(self.out, stored["output"])
            if problem is not None:
                raise OutputError(
                    f"{str(self.out)!r} is not the table its sweep manifest "
                    f"{str(self.manifest_path)!r} recorded ({problem}); it changed after the "
                    "sweep finished: move it away to compute the sweep again, or choose "
                    "another output"
                )
            self.finished = True
        else:
            self.done = self.chunks.scan()
        return stored

    def _manifest(
        self, complete: bool, diverged: int | None = None, output: dict[str, Any] | None = None
    ) -> dict[str, Any]:
        return {
            "kind": MANIFEST_KIND,
            "complete": complete,
            "definition": self.definition,
            "columns": self.columns,
            "n_chunks": self.n_chunks,
            "diverged": diverged,
            "data": self.out.name,
            "output": output,
        }

    def _manifest_limit(self) -> int:
        """Largest manifest read: twice this sweep's own (a larger one cannot be the same)."""
        return 2 * len(json.dumps(self._manifest(False), indent=2)) + 65536

    def _write_manifest(
        self, complete: bool, diverged: int | None = None, output: dict[str, Any] | None = None
    ) -> None:
        write_json(self.manifest_path, self._manifest(complete, diverged, output))

    def chunk_rows(self, k: int) -> int:
        """Number of runs of chunk ``k``."""
        return self.chunks.rows(k)

    def tasks(self, pending: list[int]) -> Iterator[tuple[int, Any, dict[str, list[Any]]]]:
        """(chunk index, base configuration, varied columns) of each pending chunk."""
        for k in pending:
            lo, hi = k * self.chunk_size, min((k + 1) * self.chunk_size, self.n_runs)
            yield k, self.sweep.base, self.sweep.columns(lo, hi)

    def _assemble(self) -> tuple[int, int, dict[str, Any]]:
        """Concatenate the chunks, each verified again, into ``out``.

        Returns (rows written, failed runs, the manifest's ``output`` record).

        Raises
        ------
        OutputError
            If a chunk does not verify, or the chunks do not hold exactly one row
            per run (nothing is then written, and the manifest stays incomplete).
        """
        failures = rows = 0
        if self.fmt == "csv":
            with atomic_open(self.out, "wb") as handle:
                dest = HashingWriter(handle)
                dest.write((",".join(self.columns) + "\n").encode())
                for k in range(self.n_chunks):
                    data = self.chunks.load(k)
                    lines = data.split(b"\n")[:-1]
                    rows += len(lines)
                    failures += sum(not line.endswith(b",") for line in lines)
                    dest.write(data)
                self._check_rows(rows)
            return rows, failures, dest.record(rows)
        import pyarrow.compute as pc
        import pyarrow.parquet as pq

        with atomic_open(self.out, "wb") as handle:
            dest = HashingWriter(handle)
            writer = None
            for k in range(self.n_chunks):
                table = self.chunks.load(k)
                rows += table.num_rows
                failures += int(pc.sum(pc.not_equal(table[FAILURE_COLUMN], "")).as_py() or 0)
                if writer is None:
                    writer = pq.ParquetWriter(dest, table.schema)
                writer.write_table(table)
            if writer is not None:
                writer.close()
            self._check_rows(rows)
        return rows, failures, dest.record(rows)

    def _check_rows(self, rows: int) -> None:
        if rows != self.n_runs:
            raise OutputError(
                f"the chunks of {str(self.out)!r} hold {rows} rows, not the sweep's "
                f"{self.n_runs}; nothing was written, run the sweep again to redo them"
            )

    def run(
        self,
        executor: Executor | None = None,
        *,
        progress: bool | None = None,
        on_chunk: Callable[[int], None] | None = None,
    ) -> SweepReport:
        """Compute the missing chunks and assemble ``out``.

        Parameters
        ----------
        executor : callable, optional
            Runs the chunk tasks elsewhere (Dask); default: in-process, all cores.
        progress : bool or None
            The progress bar on standard error (:func:`sweep_bar`): ``None``
            draws it on a terminal outside CI, ``True``/``False`` force it.
        on_chunk : callable, optional
            Called with each chunk index after its file is written (a test hook).
        """
        with sweep_lock(self.out):
            return self._run_locked(executor, progress, on_chunk)

    def _run_locked(
        self,
        executor: Executor | None,
        progress: bool | None,
        on_chunk: Callable[[int], None] | None,
    ) -> SweepReport:
        stored = self.check()
        if stored is not None and self.finished:
            self.chunks.clean()
            return SweepReport(
                self.out, stored["output"]["rows"], self.n_chunks, 0, self.n_chunks,
                int(stored["diverged"] or 0), already_complete=True,
            )  # fmt: skip
        done = self.done
        self._write_manifest(complete=False)
        self.parts.mkdir(parents=True, exist_ok=True)
        pending = [k for k in range(self.n_chunks) if k not in done]
        bar = sweep_bar(self.n_runs, sum(self.chunk_rows(k) for k in done), progress)
        if executor is None:

            def executor(tasks):  # type: ignore[no-untyped-def]
                for k, base, columns in tasks:
                    yield k, compute_chunk(base, columns)

        try:
            for k, chunk in executor(self.tasks(pending)):
                if len(chunk[STATUS_COLUMN]) != self.chunk_rows(k):
                    raise OutputError(
                        f"chunk {k} came back with {len(chunk[STATUS_COLUMN])} rows, not "
                        f"{self.chunk_rows(k)}; it was not written"
                    )
                self.chunks.write(k, chunk)
                bar.update(len(chunk[STATUS_COLUMN]))
                if on_chunk is not None:
                    on_chunk(k)
        finally:
            bar.close()
        rows, failures, output = self._assemble()
        self._write_manifest(complete=True, diverged=failures, output=output)
        self.chunks.clean()
        return SweepReport(self.out, rows, self.n_chunks, len(pending), len(done), failures)


def run_sweep(
    base: Any,
    out: str | Path,
    *,
    grid: Sequence[Axis] | None = None,
    samples: str | Path | None = None,
    chunk_size: int = 1000,
    scheduler: str | None = None,
    workers: int | None = None,
    connect_timeout: float = 10.0,
    progress: bool | None = None,
    on_chunk: Callable[[int], None] | None = None,
    user_keys: frozenset[str] = frozenset(),
) -> SweepReport:
    """Define, check and run a sweep; everything is validated before any write.

    Parameters
    ----------
    base : Config
        The configuration of the keys that do not vary.
    out : str or Path
        Result table, ``.csv`` or ``.parquet``.
    grid : sequence of Axis, optional
        The grid's axes (Cartesian product, last fastest; the CLI parses
        ``--grid`` into them with :func:`scanvib.cli.parsing.parse_grid`).
    samples : str or Path, optional
        Sample table CSV (header = keys), instead of ``grid``.
    chunk_size : int
        Runs per chunk file (the unit of resumption).
    scheduler, workers : optional
        Run on an existing Dask scheduler, or on a local cluster of N workers.
    connect_timeout : float
        Seconds to wait for the Dask scheduler.
    progress, on_chunk : optional
        See :meth:`SweepRunner.run`.
    user_keys : frozenset of str
        The ``section.key`` the user set in ``base``; one that the sweep also
        varies would have no effect, and is refused.
    """
    if bool(grid) == (samples is not None):
        raise ConfigError(
            "sweep.grid and sweep.samples are both given or both missing; allowed: one of them"
        )
    sweep = Sweep.from_grid(base, grid) if grid else Sweep.from_samples(base, samples)  # type: ignore[arg-type]
    check_settings(base, user_keys, fixed=set(sweep.keys) | STUDY_SETS,
                   fixed_why="the sweep sets it for each run")  # fmt: skip
    runner = SweepRunner(sweep, out, chunk_size)
    runner.check()
    if scheduler is None and workers is None:
        return runner.run(progress=progress, on_chunk=on_chunk)
    from scanvib.tuning.executors import dask_client, dask_executor

    with dask_client(scheduler, workers, connect_timeout) as client:
        return runner.run(dask_executor(client), progress=progress, on_chunk=on_chunk)

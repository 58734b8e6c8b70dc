"""Hostile inputs across every command (issue 11): the acceptance suite.

Every failure case goes through :func:`refused`, which asserts, for one
``scanvib`` invocation run in-process in a fresh working folder:

* the exit status (2 bad input, 3 a failed run);
* exactly one ``scanvib: error:`` line on stderr, every other line a
  ``scanvib: warning:`` or a progress line, and no traceback;
* the fields (or paths) the message must name;
* every file and folder under the working folder byte-identical afterwards
  (inputs unchanged, no partial output, no new or empty folder, no
  temporary file left);
* no raw Python warning escaping to the terminal.

The classes follow the issue's list (1 to 10). Subprocesses are used only for
what needs a real process: a closed pipe, ``/dev/zero``, a lock held by a
running sweep.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import math
import os
import re
import resource
import shutil
import signal
import subprocess
import sys
import time
import tomllib
import traceback
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from scanvib.cli import main

# --------------------------------------------------------------------------------------------
# The shared harness
# --------------------------------------------------------------------------------------------

ERROR = "scanvib: error:"
WARNING = "scanvib: warning:"
#: What ``main`` prints when the user presses Ctrl-C.
INTERRUPTED = "scanvib: interrupted"
#: Progress lines the commands may print on stderr (paper, experiment, compare, robustness).
PROGRESS = (re.compile(r"^run \S"), re.compile(r"^nominal run$"), re.compile(r"^\d+ runs on "))
#: Warning categories Python's default filters hide from a user: not a leak.
HIDDEN_WARNINGS = (DeprecationWarning, PendingDeprecationWarning, ImportWarning, ResourceWarning)
#: Wall-time allowance for a refusal that must come "within a second" (import, first calls).
REFUSE_WITHIN = 5.0
#: The same for a fresh process (Python and scanvib imports take ~1.5-2 s on this machine).
REFUSE_WITHIN_PROCESS = 10.0
#: Memory a guarded in-process call may add before allocation fails (protects the machine).
GUARD_HEADROOM = 3 * 2**30
#: A short successful run.
SHORT = ("--duration", "1.5", "--set", "simulation.window_start=0.5")
#: The paper's design at 1 kHz with ideal sensors: rig features without sensor noise.
SAMPLED = ("--set", "controller.sample_rate=1000")


def strict_json(text: str) -> Any:
    """``json.loads`` that refuses ``NaN``, ``Infinity`` and ``-Infinity`` (not JSON)."""

    def refuse(name: str) -> Any:
        raise ValueError(f"{name} is not JSON")

    return json.loads(text, parse_constant=refuse)


def snapshot(root: Path) -> dict[str, tuple[Any, ...]]:
    """Every entry under ``root``: folders, files (with their SHA-256) and links."""
    out: dict[str, tuple[Any, ...]] = {}
    for dirpath, dirnames, filenames in os.walk(root):
        base = Path(dirpath)
        for name in dirnames + filenames:
            path = base / name
            rel = str(path.relative_to(root))
            if path.is_symlink():
                out[rel] = ("link", os.readlink(path))
            elif path.is_dir():
                out[rel] = ("dir",)
            else:
                try:
                    out[rel] = ("file", hashlib.sha256(path.read_bytes()).hexdigest())
                except OSError as exc:
                    out[rel] = ("unreadable", exc.errno)
    return out


def describe_changes(before: dict[str, Any], after: dict[str, Any]) -> str:
    new = sorted(set(after) - set(before))
    gone = sorted(set(before) - set(after))
    changed = sorted(k for k in set(before) & set(after) if before[k] != after[k])
    return f"new: {new}; removed: {gone}; changed: {changed}"


def _vm_bytes() -> int:
    with open("/proc/self/statm") as handle:
        return int(handle.read().split()[0]) * resource.getpagesize()


@contextlib.contextmanager
def guarded(seconds: float) -> Iterator[None]:
    """Cap this process's address space and wall time around one call.

    A command that would allocate tens of GB (or loop for hours) before its
    fix fails fast with MemoryError / TimeoutError instead of taking the
    shared machine down with it. Both limits are restored afterwards.
    """
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    cap = _vm_bytes() + GUARD_HEADROOM
    if hard != resource.RLIM_INFINITY:
        cap = min(cap, hard)

    def alarm(signum: int, frame: Any) -> None:
        raise TimeoutError(f"still running after {seconds:g} s (a hang)")

    previous = signal.signal(signal.SIGALRM, alarm)
    resource.setrlimit(resource.RLIMIT_AS, (cap, hard))
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


@dataclass
class Outcome:
    """What one invocation did."""

    argv: tuple[str, ...]
    code: int
    out: str
    err: str
    seconds: float
    leaked: list[str] = field(default_factory=list)

    @property
    def errors(self) -> list[str]:
        return [line for line in self.err.splitlines() if line.startswith(ERROR)]

    @property
    def warnings(self) -> list[str]:
        return [line for line in self.err.splitlines() if line.startswith(WARNING)]

    @property
    def message(self) -> str:
        return self.errors[0] if self.errors else ""

    def __str__(self) -> str:
        return (
            f"scanvib {' '.join(map(repr, self.argv))} -> exit {self.code} in "
            f"{self.seconds:.2f} s\n--- stdout ---\n{self.out[-3000:]}\n--- stderr ---\n"
            f"{self.err[-6000:]}\n--- leaked warnings ---\n{self.leaked}"
        )


def stray_stderr(err: str) -> list[str]:
    """stderr lines that are neither scanvib's own lines nor progress."""
    return [
        line
        for line in err.splitlines()
        if line.strip()
        and not line.startswith((ERROR, WARNING, INTERRUPTED))
        and not any(p.match(line) for p in PROGRESS)
    ]


class Cli:
    """Runs ``scanvib`` in-process in the test's working folder."""

    def __init__(self, root: Path, capsys: pytest.CaptureFixture[str]) -> None:
        self.root = root
        self.capsys = capsys

    def run(self, *argv: str, timeout: float = 180.0) -> Outcome:
        self.capsys.readouterr()  # drop anything printed by the set-up
        start = time.perf_counter()
        extra = ""
        with warnings.catch_warnings(record=True) as caught:
            try:
                with guarded(timeout):
                    code = main(list(argv))
            except SystemExit as exc:  # argparse usage errors
                code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
            except BaseException:  # what a user would see as a traceback (exit 1)
                code = 1
                extra = traceback.format_exc()
        seconds = time.perf_counter() - start
        out, err = self.capsys.readouterr()
        leaked = [
            f"{w.category.__name__}: {w.message} ({w.filename}:{w.lineno})"
            for w in caught
            if not issubclass(w.category, HIDDEN_WARNINGS)
        ]
        return Outcome(tuple(argv), int(code), out, err + extra, seconds, leaked)


@pytest.fixture
def cli(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> Cli:
    """An in-process runner whose working folder is a fresh ``tmp_path``."""
    monkeypatch.chdir(tmp_path)
    return Cli(tmp_path, capsys)


def assert_clean_stderr(res: Outcome) -> None:
    """No traceback, no raw warning, nothing but scanvib's lines and progress on stderr."""
    assert "Traceback" not in res.err, res
    assert not stray_stderr(res.err), f"stray stderr lines {stray_stderr(res.err)}\n{res}"
    assert not res.leaked, f"raw Python warnings reached the user\n{res}"


def refused(
    cli: Cli,
    *argv: str,
    status: int = 2,
    fields: Sequence[str] = (),
    within: float | None = None,
    timeout: float = 180.0,
) -> Outcome:
    """Run ``scanvib ARGV`` and assert a clean refusal (see the module docstring).

    Parameters
    ----------
    status : int
        The expected exit status (2 bad input, 3 failed run).
    fields : sequence of str
        Texts the error line must contain (field names, paths).
    within : float, optional
        Largest wall time of the refusal, s.
    """
    before = snapshot(cli.root)
    res = cli.run(*argv, timeout=timeout)
    after = snapshot(cli.root)
    if os.environ.get("HOSTILE_LOG"):  # review aid: every refusal, one line each
        with open(os.environ["HOSTILE_LOG"], "a", encoding="utf-8") as log:
            log.write(f"{res.code} {res.seconds:6.2f}s {argv!r}\n    {res.err.strip()!r}\n")
    assert res.code == status, res
    assert "Traceback" not in res.err, res
    assert len(res.errors) == 1, f"expected exactly one '{ERROR}' line\n{res}"
    assert not stray_stderr(res.err), f"stray stderr lines {stray_stderr(res.err)}\n{res}"
    for text in fields:
        assert text in res.message, f"the message does not name {text!r}\n{res}"
    assert after == before, f"the working folder changed: {describe_changes(before, after)}\n{res}"
    if within is not None:
        assert res.seconds < within, f"refused only after {res.seconds:.2f} s\n{res}"
    assert not res.leaked, f"raw Python warnings reached the user\n{res}"
    return res


def succeeded(cli: Cli, *argv: str, timeout: float = 180.0) -> Outcome:
    """Run ``scanvib ARGV`` and assert exit 0 with a clean stderr."""
    res = cli.run(*argv, timeout=timeout)
    assert res.code == 0, res
    assert_clean_stderr(res)
    assert not res.errors, res
    return res


# --------------------------------------------------------------------------------------------
# Input files
# --------------------------------------------------------------------------------------------

#: A valid configuration whose one key takes effect in every preset.
CFG_TEXT = "[plant]\nd = 0.8\n"
LOG_HEADER = ("t", "u", "drive_vel", "drive_acc", "head_acc")


def log_arrays(n: int = 400, h: float = 1e-3, standstill: bool = True, seed: int = 0) -> np.ndarray:
    """A plausible rig log (columns of :data:`LOG_HEADER`): rest, then a step of u."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * h
    u = np.where(t >= 0.2 * n * h, 0.1, 0.0) if standstill else np.full(n, 0.1)
    bt, ct = 0.55, 0.55
    decay = math.exp(-ct * h)  # exact for u held over a sample: stable at any h
    v = np.zeros(n)
    for i in range(1, n):
        v[i] = v[i - 1] * decay + bt * u[i - 1] / ct * (1.0 - decay)
    acc = bt * u - ct * v
    drive = acc + 0.3 + rng.normal(0.0, 0.02, n)
    head = acc - 0.2 + rng.normal(0.0, 0.02, n)
    if not standstill:
        v = v + 0.01
    return np.column_stack([t, u, v, drive, head])


def table_text(
    header: Sequence[str], data: np.ndarray, poison: dict[tuple[int, int], str] | None = None
) -> str:
    """CSV text of ``data`` (repr of each float), some cells replaced by ``poison``."""
    poison = poison or {}
    lines = [",".join(header)]
    for i, row in enumerate(data):
        lines.append(",".join(poison.get((i, j), repr(float(x))) for j, x in enumerate(row)))
    return "\n".join(lines) + "\n"


def write_log(path: Path, **kwargs: Any) -> Path:
    poison = kwargs.pop("poison", None)
    bom = kwargs.pop("bom", False)
    text = table_text(LOG_HEADER, log_arrays(**kwargs), poison)
    path.write_text(("\ufeff" if bom else "") + text, encoding="utf-8")
    return path


def write_plan(path: Path, seconds: float = 2.0, bom: bool = False) -> Path:
    t = np.arange(round(seconds * 1000)) * 1e-3
    u = np.where((t > 0.2) & (t < 1.0), 0.5, 0.0)
    path.write_text(("\ufeff" if bom else "") + table_text(("t", "u"), np.column_stack([t, u])))
    return path


def populate(root: Path, spec: dict[str, str]) -> None:
    """Create the input files named in ``spec`` (name → kind) under ``root``.

    Kinds: ``cfg`` (TOML), ``log`` (rig log), ``plan`` (t,u), ``samples``
    (sweep sample table), ``dir``, ``file`` (a plain text file),
    ``symlink:TARGET`` and ``hardlink:TARGET``.
    """
    for name, kind in spec.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if kind == "cfg":
            path.write_text(CFG_TEXT)
        elif kind == "log":
            write_log(path)
        elif kind == "plan":
            write_plan(path)
        elif kind == "samples":
            path.write_text("controller.beta\n10\n20\n")
        elif kind == "dir":
            path.mkdir(exist_ok=True)
        elif kind == "file":
            path.write_text("a user's notes\n")
        elif kind.startswith("symlink:"):
            os.symlink(kind.split(":", 1)[1], path)
        elif kind.startswith("hardlink:"):
            os.link(root / kind.split(":", 1)[1], path)
        else:  # pragma: no cover - a typo in a case table
            raise AssertionError(kind)


@pytest.fixture(scope="module")
def rig_logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Logs made by scanvib itself: a short mems run and a 16 s identification plan."""
    root = tmp_path_factory.mktemp("rig")
    plan, rig16, mems = root / "plan.csv", root / "rig16.csv", root / "mems.csv"
    sink = io.StringIO()
    with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
        codes = [
            main(["simulate", "--preset", "mems", *SHORT, "--log", str(mems)]),
            main(
                [
                    "testplan",
                    "--out",
                    str(plan),
                    "--u-max",
                    "4",
                    "--speed-max",
                    "0.1",
                    "--duration",
                    "16",
                ]
            ),
            main(
                [
                    "simulate",
                    "--preset",
                    "mems",
                    "--controller",
                    "open-loop",
                    "--input",
                    str(plan),
                    "--log",
                    str(rig16),
                ]
            ),
        ]
    assert codes == [0, 0, 0], sink.getvalue()
    return {"mems": mems, "plan": plan, "rig16": rig16}


def poisoned_copy(src: Path, dest: Path, row: int, column: str, text: str) -> Path:
    """``src`` with one cell of data row ``row`` (0-based) replaced by ``text``."""
    lines = src.read_text(encoding="utf-8").splitlines()
    start = next(i for i, line in enumerate(lines) if not line.startswith("#"))
    header = lines[start].split(",")
    cells = lines[start + 1 + row].split(",")
    cells[header.index(column)] = text
    lines[start + 1 + row] = ",".join(cells)
    dest.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return dest


def read_csv(path: Path) -> tuple[list[str], list[list[str]]]:
    with path.open(newline="", encoding="utf-8") as handle:
        rows = [r for r in csv.reader(handle) if r]
    return rows[0], rows[1:]


# --------------------------------------------------------------------------------------------
# 1. Outputs that destroy inputs or each other
# --------------------------------------------------------------------------------------------

MEMS = ("--preset", "mems")
TESTPLAN = ("--u-max", "4", "--speed-max", "0.1")
OUTPUT_CASES: list[tuple[str, dict[str, str], tuple[str, ...], tuple[str, ...]]] = [
    # id, inputs, argv, texts the message names
    ("simulate-out-is-its-sidecar", {}, ("simulate", "--out", "r.json"), ("r.json",)),
    ("simulate-out-equals-log", {}, ("simulate", *MEMS, "--out", "a.csv", "--log", "a.csv"),
     ("a.csv",)),
    ("simulate-log-is-out-sidecar", {}, ("simulate", *MEMS, "--out", "a.csv", "--log", "a.json"),
     ("a.json",)),
    ("simulate-two-sidecars-collide", {},
     ("simulate", *MEMS, "--out", "a.csv", "--log", "a.tsv"), ("a.",)),
    ("simulate-same-file-two-spellings", {},
     ("simulate", *MEMS, "--out", "./a.csv", "--log", "a.csv"), ("a.csv",)),
    ("simulate-same-file-via-dotdot", {"sub": "dir"},
     ("simulate", *MEMS, "--out", "sub/../a.csv", "--log", "a.csv"), ("a.csv",)),
    ("simulate-open-loop-out-is-input", {"plan.csv": "plan"},
     ("simulate", "--controller", "open-loop", "--input", "plan.csv", "--out", "plan.csv"),
     ("plan.csv",)),
    ("simulate-open-loop-log-is-input", {"plan.csv": "plan"},
     ("simulate", *MEMS, "--controller", "open-loop", "--input", "plan.csv", "--log", "plan.csv"),
     ("plan.csv",)),
    ("simulate-open-loop-sidecar-is-input", {"plan.json": "plan"},
     ("simulate", "--controller", "open-loop", "--input", "plan.json", "--out", "plan.csv"),
     ("plan.json",)),
    ("simulate-out-is-config", {"cfg.toml": "cfg"},
     ("simulate", "--config", "cfg.toml", "--out", "cfg.toml"), ("cfg.toml",)),
    ("simulate-sidecar-is-config", {"cfg.json": "cfg"},
     ("simulate", "--config", "cfg.json", "--out", "cfg.csv"), ("cfg.json",)),
    ("simulate-out-symlink-to-config", {"cfg.toml": "cfg", "link.csv": "symlink:cfg.toml"},
     ("simulate", "--config", "cfg.toml", "--out", "link.csv"), ("link.csv",)),
    ("simulate-out-hardlink-to-config", {"cfg.toml": "cfg", "hard.csv": "hardlink:cfg.toml"},
     ("simulate", "--config", "cfg.toml", "--out", "hard.csv"), ("hard.csv",)),
    ("simulate-log-symlink-to-config", {"cfg.toml": "cfg", "link.csv": "symlink:cfg.toml"},
     ("simulate", *MEMS, "--config", "cfg.toml", "--log", "link.csv"), ("link.csv",)),
    ("simulate-out-empty", {}, ("simulate", "--out", ""), ()),
    ("simulate-log-empty", {}, ("simulate", *MEMS, "--log", ""), ()),
    ("paper-out-empty", {}, ("paper", "--out", ""), ()),
    ("paper-params-json-is-config", {"res/params.json": "cfg"},
     ("paper", "--config", "res/params.json", "--out", "res"), ("params.json",)),
    ("analyze-json-is-config", {"cfg.toml": "cfg"},
     ("analyze", "--config", "cfg.toml", "--json", "cfg.toml"), ("cfg.toml",)),
    ("analyze-json-empty", {}, ("analyze", "--json", ""), ()),
    ("analyze-out-empty", {}, ("analyze", "--out", ""), ()),
    ("sweep-out-is-samples", {"s.csv": "samples"},
     ("sweep", "--samples", "s.csv", "--out", "s.csv"), ("s.csv",)),
    ("sweep-manifest-is-samples", {"s.json": "samples"},
     ("sweep", "--samples", "s.json", "--out", "s.csv"), ("s.json",)),
    ("sweep-manifest-is-config", {"s.json": "cfg"},
     ("sweep", "--config", "s.json", "--grid", "controller.beta=10,20", "--out", "s.csv"),
     ("s.json",)),
    ("sweep-out-empty", {}, ("sweep", "--grid", "controller.beta=10,20", "--out", ""), ()),
    ("tune-out-is-config", {"cfg.toml": "cfg"},
     ("tune", "--config", "cfg.toml", "--out", "cfg.toml"), ("cfg.toml",)),
    ("tune-out-equals-report", {}, ("tune", "--out", "d.toml", "--report", "d.toml"),
     ("d.toml",)),
    ("tune-out-empty", {}, ("tune", "--out", ""), ()),
    ("testplan-out-is-config", {"cfg.toml": "cfg"},
     ("testplan", "--config", "cfg.toml", "--out", "cfg.toml", *TESTPLAN), ("cfg.toml",)),
    ("testplan-sidecar-is-config", {"plan.json": "cfg"},
     ("testplan", "--config", "plan.json", "--out", "plan.csv", *TESTPLAN), ("plan.json",)),
    ("testplan-out-empty", {}, ("testplan", "--out", "", *TESTPLAN), ()),
    ("export-c-readme-is-config", {"ctrl/README.md": "cfg"},
     ("export-c", "--config", "ctrl/README.md", "--out", "ctrl"), ("README.md",)),
    ("export-c-out-empty", {}, ("export-c", "--out", ""), ()),
    ("compare-report-is-config", {"res/report.md": "cfg"},
     ("compare", "--config", "res/report.md", "--out", "res"), ("report.md",)),
    ("identify-out-is-log", {"log.csv": "log"}, ("identify", "log.csv", "--out", "log.csv"),
     ("log.csv",)),
    ("identify-out-hardlink-to-log", {"log.csv": "log", "hard.toml": "hardlink:log.csv"},
     ("identify", "log.csv", "--out", "hard.toml"), ("hard.toml",)),
    ("identify-out-symlink-to-config", {"log.csv": "log", "cfg.toml": "cfg",
                                        "p.toml": "symlink:cfg.toml"},
     ("identify", "log.csv", "--config", "cfg.toml", "--out", "p.toml"), ("p.toml",)),
    ("identify-out-in-report", {"log.csv": "log"},
     ("identify", "log.csv", "--out", "rep/report.md", "--report", "rep"), ("report.md",)),
    ("identify-report-is-log", {"log.csv": "log"},
     ("identify", "log.csv", "--out", "p.toml", "--report", "log.csv"), ("log.csv",)),
    ("identify-out-empty", {"log.csv": "log"}, ("identify", "log.csv", "--out", ""), ()),
    ("replay-out-is-log", {"log.csv": "log"}, ("replay", "log.csv", "--out", "log.csv"),
     ("log.csv",)),
    ("replay-sidecar-is-log", {"rig.json": "log"}, ("replay", "rig.json", "--out", "rig.csv"),
     ("rig.json",)),
    ("replay-out-symlink-to-log", {"log.csv": "log", "link.csv": "symlink:log.csv"},
     ("replay", "log.csv", "--out", "link.csv"), ("link.csv",)),
    ("replay-out-hardlink-to-log", {"log.csv": "log", "hard.csv": "hardlink:log.csv"},
     ("replay", "log.csv", "--out", "hard.csv"), ("hard.csv",)),
    ("replay-out-is-config", {"log.csv": "log", "cfg.toml": "cfg"},
     ("replay", "log.csv", "--config", "cfg.toml", "--out", "cfg.toml"), ("cfg.toml",)),
    ("replay-sidecar-is-config", {"log.csv": "log", "r.json": "cfg"},
     ("replay", "log.csv", "--config", "r.json", "--out", "r.csv"), ("r.json",)),
    ("replay-out-empty", {"log.csv": "log"}, ("replay", "log.csv", "--out", ""), ()),
]  # fmt: skip


@pytest.mark.parametrize(
    ("spec", "argv", "names"),
    [pytest.param(spec, argv, names, id=name) for name, spec, argv, names in OUTPUT_CASES],
)
def test_outputs_never_destroy_inputs_or_each_other(
    cli: Cli, spec: dict[str, str], argv: tuple[str, ...], names: tuple[str, ...]
) -> None:
    populate(cli.root, spec)
    refused(cli, *argv, fields=names, within=REFUSE_WITHIN)  # before any work starts


def test_output_absolute_path_to_the_log_is_refused(cli: Cli) -> None:
    populate(cli.root, {"log.csv": "log"})
    refused(cli, "replay", "log.csv", "--out", str(cli.root / "log.csv"), fields=("log.csv",))


def test_user_files_in_an_output_folder_are_kept(cli: Cli) -> None:
    populate(cli.root, {"ctrl/notes.txt": "file"})
    before = (cli.root / "ctrl/notes.txt").read_bytes()
    succeeded(cli, "export-c", "--out", "ctrl")
    assert (cli.root / "ctrl/notes.txt").read_bytes() == before
    assert (cli.root / "ctrl/scanvib_ctrl.c").is_file()


def test_simulate_writes_csv_and_sidecar_side_by_side(cli: Cli) -> None:
    res = succeeded(cli, "simulate", *SHORT, "--out", "r.csv")
    metrics = strict_json(res.out)
    header, rows = read_csv(cli.root / "r.csv")
    assert header[0] == "t" and len(rows) == round(1.5 / 1e-4) + 1
    side = strict_json((cli.root / "r.json").read_text())
    assert side["metrics"]["vib_rms"] == pytest.approx(metrics["vib_rms"], rel=1e-12)


# --------------------------------------------------------------------------------------------
# 2. Tracebacks: unreadable inputs, unwritable outputs, closed pipes
# --------------------------------------------------------------------------------------------

BAD_TOML: dict[str, bytes] = {
    "binary": bytes(range(256)) * 4,
    "latin-1": "[plant]\nd = 0.8  # réglé\n".encode("latin-1"),
    "utf-16": "[plant]\nd = 0.8\n".encode("utf-16"),
    "nul-bytes": b"[plant]\nd = 0.8\x00\n",
    "png-header": b"\x89PNG\r\n\x1a\n" + b"\x00" * 64,
}


@pytest.mark.parametrize("kind", list(BAD_TOML))
@pytest.mark.parametrize("command", ["config", "simulate"])
def test_undecodable_config_file_is_one_line(cli: Cli, kind: str, command: str) -> None:
    (cli.root / "cfg.toml").write_bytes(BAD_TOML[kind])
    extra = ("--out", "r.csv") if command == "simulate" else ()
    refused(cli, command, "--config", "cfg.toml", *extra, fields=("cfg.toml",))


@pytest.mark.parametrize("h", [1e-9, 1e-12])
def test_identify_on_a_gigahertz_log_is_one_line(cli: Cli, h: float) -> None:
    write_log(cli.root / "ghz.csv", n=3000, h=h)
    refused(cli, "identify", "ghz.csv", "--out", "p.toml", "--report", "rep", fields=("ghz.csv",),
            timeout=120)  # fmt: skip


@pytest.mark.parametrize("h", [1e-9, 1e3])
def test_replay_on_an_extreme_time_base_runs_or_is_one_line(cli: Cli, h: float) -> None:
    write_log(cli.root / "odd.csv", n=300, h=h)
    res = cli.run("replay", "odd.csv", *MEMS, "--out", "r.csv")
    assert_clean_stderr(res)
    if res.code == 0:
        strict_json(res.out)
        strict_json((cli.root / "r.json").read_text())
    else:
        assert res.code == 2 and len(res.errors) == 1, res
        assert not (cli.root / "r.csv").exists(), res


def test_a_folder_as_config_file(cli: Cli) -> None:
    populate(cli.root, {"cfg.toml": "dir"})
    refused(cli, "config", "--config", "cfg.toml", fields=("cfg.toml",))


def test_utf8_bom_config_file_is_accepted(cli: Cli) -> None:
    (cli.root / "cfg.toml").write_text("\ufeff[plant]\nd = 0.8\n", encoding="utf-8")
    res = succeeded(cli, "config", "--config", "cfg.toml")
    assert tomllib.loads(res.out)["plant"]["d"] == 0.8


LONG = "x" * 296


@pytest.mark.parametrize(
    "argv",
    [
        pytest.param(("simulate", *SHORT, "--out", f"{LONG}.csv"), id="simulate"),
        pytest.param(("simulate", *MEMS, *SHORT, "--log", f"{LONG}.csv"), id="simulate-log"),
        pytest.param(("paper", "--out", LONG), id="paper"),
        pytest.param(("testplan", "--out", f"{LONG}.csv", *TESTPLAN), id="testplan"),
        pytest.param(("analyze", "--json", f"{LONG}.json"), id="analyze"),
        pytest.param(("tune", "--out", f"{LONG}.toml"), id="tune"),
        pytest.param(
            ("sweep", "--grid", "controller.beta=10,20", "--out", f"{LONG}.csv"), id="sweep"
        ),
        pytest.param(("export-c", "--out", LONG), id="export-c"),
        pytest.param(("identify", "log.csv", "--out", f"{LONG}.toml"), id="identify"),
        pytest.param(("replay", "log.csv", "--out", f"{LONG}.csv"), id="replay"),
    ],
)
def test_a_300_character_file_name_is_one_line(cli: Cli, argv: tuple[str, ...]) -> None:
    populate(cli.root, {"log.csv": "log"})
    refused(cli, *argv, within=REFUSE_WITHIN)


def test_a_300_character_input_name_is_one_line(cli: Cli) -> None:
    refused(cli, "replay", f"{LONG}.csv", "--out", "r.csv")
    refused(cli, "config", "--config", f"{LONG}.toml")


@pytest.fixture
def readonly(tmp_path: Path) -> Iterator[Path]:
    """A folder nobody (not even root) can create files in."""
    path = tmp_path / "ro"
    path.mkdir()
    (path / "keep.txt").write_text("existing\n")
    locked = False
    if os.geteuid() == 0 and shutil.which("chattr"):
        locked = subprocess.run(["chattr", "+i", str(path)], capture_output=True).returncode == 0
    else:
        path.chmod(0o555)
    try:
        yield path
    finally:
        if locked:
            subprocess.run(["chattr", "-i", str(path)], capture_output=True)
        path.chmod(0o755)


READONLY_CASES = [
    pytest.param(("simulate", *SHORT, "--out", "ro/r.csv"), id="simulate"),
    pytest.param(("simulate", *SHORT, "--out", "ro/sub/r.csv"), id="simulate-subfolder"),
    pytest.param(("paper", "--out", "ro/paper"), id="paper"),
    pytest.param(("analyze", "--json", "ro/a.json"), id="analyze"),
    pytest.param(("testplan", "--out", "ro/plan.csv", *TESTPLAN), id="testplan"),
    pytest.param(("tune", "--out", "ro/d.toml"), id="tune"),
    pytest.param(("sweep", "--grid", "controller.beta=10,20", "--out", "ro/s.csv"), id="sweep"),
    pytest.param(("export-c", "--out", "ro/ctrl"), id="export-c"),
    pytest.param(("experiment", "--out", "ro/exp"), id="experiment"),
    pytest.param(("robustness", "--out", "ro/rob"), id="robustness"),
    pytest.param(("compare", "--out", "ro/cmp"), id="compare"),
    pytest.param(("identify", "log.csv", "--out", "ro/p.toml"), id="identify"),
    pytest.param(("replay", "log.csv", "--out", "ro/r.csv"), id="replay"),
]


@pytest.mark.parametrize("argv", READONLY_CASES)
def test_an_output_in_a_read_only_folder_is_one_line(
    cli: Cli, readonly: Path, argv: tuple[str, ...]
) -> None:
    populate(cli.root, {"log.csv": "log"})
    refused(cli, *argv, fields=("ro",), within=REFUSE_WITHIN)


@pytest.mark.parametrize(
    "argv",
    [
        pytest.param(("simulate", *SHORT, "--out", "notes.txt/r.csv"), id="simulate"),
        pytest.param(("paper", "--out", "notes.txt/paper"), id="paper"),
        pytest.param(("paper", "--out", "notes.txt"), id="paper-out-is-a-file"),
        pytest.param(("testplan", "--out", "notes.txt/p.csv", *TESTPLAN), id="testplan"),
        pytest.param(("export-c", "--out", "notes.txt"), id="export-c-out-is-a-file"),
    ],
)
def test_an_output_under_a_file_is_one_line(cli: Cli, argv: tuple[str, ...]) -> None:
    populate(cli.root, {"notes.txt": "file"})
    refused(cli, *argv, fields=("notes.txt",), within=REFUSE_WITHIN)


def run_process(
    argv: Sequence[str], cwd: Path, *, timeout: float = 60.0, close_stdout: bool = False,
    memory: int | None = None,
) -> tuple[int, str, str, float]:  # fmt: skip
    """Run ``python -m scanvib ARGV``: (exit status, stdout, stderr, wall time)."""

    def limit() -> None:
        if memory is not None:
            resource.setrlimit(resource.RLIMIT_AS, (memory, memory))

    start = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-m", "scanvib", *argv], cwd=cwd, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, preexec_fn=limit, text=True,
    )  # fmt: skip
    out = ""
    try:
        if close_stdout:  # a reader that went away, as `| head -c 10` does
            assert proc.stdout is not None
            proc.stdout.close()
            err = proc.stderr.read() if proc.stderr else ""
            proc.wait(timeout=timeout)
        else:
            out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        raise AssertionError(f"scanvib {' '.join(argv)} still ran after {timeout} s") from None
    return proc.returncode, out, err, time.perf_counter() - start


@pytest.mark.parametrize(
    "argv",
    [
        pytest.param(("config", "--preset", "mems"), id="config"),
        pytest.param(("testplan", "--out", "plan.csv", *TESTPLAN), id="testplan"),
    ],
)
def test_output_into_a_closed_pipe_is_not_a_traceback(tmp_path: Path, argv: Sequence[str]) -> None:
    code, _, err, _ = run_process(argv, tmp_path, close_stdout=True)
    assert "Traceback" not in err and "BrokenPipeError" not in err, err
    assert "Exception ignored" not in err, err
    assert not stray_stderr(err), err
    assert len([ln for ln in err.splitlines() if ln.startswith(ERROR)]) <= 1, err
    assert code in (0, 1, 2, 141, -signal.SIGPIPE), (code, err)


def test_config_piped_into_head_keeps_its_first_bytes(tmp_path: Path) -> None:
    """The shell pipeline of the issue, literally."""
    proc = subprocess.run(
        f"{sys.executable} -m scanvib config 2>err.txt | head -c 10", shell=True, cwd=tmp_path,
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    err = (tmp_path / "err.txt").read_text()
    assert len(proc.stdout) == 10, proc.stdout
    assert "Traceback" not in err and not stray_stderr(err), err


# --------------------------------------------------------------------------------------------
# 2-3. Sizes no machine holds, hangs: refused with the estimate, within a second
# --------------------------------------------------------------------------------------------

RASTER = ("--set", "scan.pattern=raster")
COST_CASES = [
    pytest.param(("simulate", "--duration", "1e9"), ("simulation.duration",), id="duration-1e9"),
    pytest.param(("simulate", "--dt", "1e-9"), ("simulation.dt",), id="dt-1e-9"),
    pytest.param(("simulate", "--duration", "1e9", "--solver", "reference"),
                 ("simulation.duration",), id="duration-1e9-reference"),
    pytest.param(("simulate", "--duration", "1e6", "--dt", "1e-6", "--out", "r.csv"),
                 ("simulation.duration",), id="duration-dt-with-out"),
    pytest.param(("simulate", *MEMS, "--duration", "1e8"), ("simulation.duration",),
                 id="mems-duration-1e8"),
    pytest.param(("simulate", *MEMS, "--set", "sensors.drive_acc_rate=1e9"),
                 ("sensors.drive_acc_rate",), id="drive-acc-rate-1e9"),
    pytest.param(("simulate", *MEMS, "--set", "sensors.head_acc_rate=1e12"),
                 ("sensors.head_acc_rate",), id="head-acc-rate-1e12"),
    pytest.param(("simulate", "--set", "controller.sample_rate=1e12"),
                 ("controller.sample_rate",), id="sample-rate-1e12"),
    pytest.param(("simulate", *MEMS, "--controller", "open-loop", "--input", "plan.csv",
                  "--set", "simulation.dt=1e-10"), ("simulation.dt",), id="open-loop-dt"),
    pytest.param(("export-c", "--sample-rate", "1e12", "--out", "ctrl"), ("sample_rate",),
                 id="export-c-1e12-hz"),
    pytest.param(("export-c", "--duration", "1e9", "--out", "ctrl"), ("simulation.duration",),
                 id="export-c-duration"),
    pytest.param(("sweep", "--grid", "controller.beta=5:160:1000000000", "--out", "s.csv"),
                 ("controller.beta",), id="sweep-grid-1e9"),
    pytest.param(("sweep", "--grid", "controller.beta=5:160:100000", "--grid",
                  "controller.alpha=1:100:100000", "--out", "s.csv"), ("controller.",),
                 id="sweep-grid-1e5x1e5"),
    pytest.param(("sweep", "--grid", "simulation.duration=3,1e9", "--out", "s.csv"),
                 ("simulation.duration",), id="sweep-one-huge-run"),
    pytest.param(("testplan", "--out", "p.csv", *TESTPLAN, "--rate", "1e9"), ("rate",),
                 id="testplan-rate-1e9"),
    pytest.param(("testplan", "--out", "p.csv", *TESTPLAN, "--duration", "1e7"), ("duration",),
                 id="testplan-duration-1e7"),
    pytest.param(("tune", "--out", "d.toml", "--starts", "1000", "--seeds", "50"), ("starts",),
                 id="tune-starts-1000-seeds-50"),
    pytest.param(("tune", "--out", "d.toml", "--maxiter", "1000000000"), ("maxiter",),
                 id="tune-maxiter-1e9"),
    pytest.param(("tune", "--out", "d.toml", "--duration", "1e9"), ("simulation.duration",),
                 id="tune-duration"),
    pytest.param(("robustness", "--out", "rob", "--runs", "1000000000"), ("runs",),
                 id="robustness-runs-1e9"),
    pytest.param(("robustness", "--out", "rob", "--runs", "10", "--duration", "1e9"),
                 ("simulation.duration",), id="robustness-duration"),
    pytest.param(("experiment", "--out", "exp", "--seeds", "1000000000"), ("seeds",),
                 id="experiment-seeds-1e9"),
    pytest.param(("experiment", "--out", "exp", "--duration", "1e9"), ("simulation.duration",),
                 id="experiment-duration"),
    pytest.param(("compare", "--out", "cmp", "--duration", "1e9"), ("simulation.duration",),
                 id="compare-duration"),
    pytest.param(("paper", "--out", "res", "--duration", "1e9"), ("simulation.duration",),
                 id="paper-duration"),
    pytest.param(("analyze", "--out", "an", "--alpha-grid", "0:200:1000000", "--T-grid",
                  "0.01:1:1000000"), ("alpha",), id="analyze-map-1e12"),
]  # fmt: skip


@pytest.mark.parametrize(("argv", "names"), COST_CASES)
def test_sizes_no_machine_holds_are_refused_within_a_second(
    cli: Cli, argv: tuple[str, ...], names: tuple[str, ...]
) -> None:
    populate(cli.root, {"plan.csv": "plan"})
    res = refused(cli, *argv, fields=names, within=REFUSE_WITHIN, timeout=60)
    assert "allowed" in res.message, res


@pytest.mark.parametrize("lines", ["1000000000", "1000000000000"])
def test_a_raster_job_of_1e9_lines_is_refused_or_cheap(cli: Cli, lines: str) -> None:
    """Either the cost check refuses it, or the job is built lazily and the run stays cheap."""
    argv = ("simulate", *SAMPLED, *RASTER, "--set", f"scan.lines={lines}", *SHORT)
    res = cli.run(*argv, timeout=60)
    assert_clean_stderr(res)
    if res.code == 0:
        strict_json(res.out)
    else:
        assert res.code == 2 and len(res.errors) == 1, res
        assert "scan.lines" in res.message and "allowed" in res.message, res
        assert res.seconds < REFUSE_WITHIN, res


@pytest.mark.parametrize(
    "argv",
    [
        pytest.param(("replay", "/dev/zero", "--out", "r.csv"), id="replay"),
        pytest.param(("identify", "/dev/zero", "--out", "p.toml"), id="identify"),
        pytest.param(
            ("simulate", "--controller", "open-loop", "--input", "/dev/zero"), id="open-loop-input"
        ),
        pytest.param(("sweep", "--samples", "/dev/zero", "--out", "s.csv"), id="sweep"),
    ],
)
def test_endless_input_files_are_refused(cli: Cli, argv: tuple[str, ...]) -> None:
    refused(cli, *argv, fields=("/dev/zero",), within=REFUSE_WITHIN, timeout=60)


def test_config_from_dev_zero_is_refused_without_reading_it_all(tmp_path: Path) -> None:
    code, out, err, seconds = run_process(
        ["config", "--config", "/dev/zero"], tmp_path, timeout=60, memory=4 * 2**30
    )
    assert code == 2, (code, err)
    assert "Traceback" not in err and not stray_stderr(err), err
    errors = [ln for ln in err.splitlines() if ln.startswith(ERROR)]
    assert len(errors) == 1 and "/dev/zero" in errors[0], err
    assert out == ""
    assert seconds < REFUSE_WITHIN_PROCESS, seconds


# --------------------------------------------------------------------------------------------
# 4. Bad results reported as success
# --------------------------------------------------------------------------------------------

TIME = re.compile(r"\bt\s*=\s*[0-9.]+(e[+-]?\d+)?\s*s\b")


@pytest.mark.parametrize(
    "argv",
    [
        pytest.param(("simulate", "--alpha", "5000", "--duration", "10"), id="alpha-5000"),
        pytest.param(
            ("simulate", "--alpha", "5000", "--duration", "10", "--out", "r.csv"),
            id="alpha-5000-out",
        ),
        pytest.param(
            ("simulate", "--alpha", "5000", "--duration", "10", "--out", "new/r.csv"),
            id="alpha-5000-new-folder",
        ),
        pytest.param(
            ("simulate", "--controller", "passive", "--passive-input", "1e9", "--out", "r.csv"),
            id="passive-runaway-speed",
        ),
        pytest.param(
            ("simulate", *MEMS, "--alpha", "5000", "--duration", "10", "--log", "rig.csv"),
            id="alpha-5000-sampled",
        ),
    ],
)
def test_an_unstable_loop_is_a_failed_run(cli: Cli, argv: tuple[str, ...]) -> None:
    res = refused(cli, *argv, status=3)
    assert TIME.search(res.message), f"no time in the message\n{res}"
    reason = res.message.split(ERROR, 1)[1]
    assert re.search(r"unstable|diverg|grow|bound", reason), f"no reason given\n{res}"


def test_an_unstable_design_fails_the_experiment(cli: Cli) -> None:
    res = refused(cli, "experiment", "--alpha", "5000", "--seeds", "1", "--out", "exp", status=3,
                  timeout=120)  # fmt: skip
    assert TIME.search(res.message), f"no time in the message\n{res}"


def test_export_c_refuses_an_unstable_design(cli: Cli) -> None:
    refused(cli, "export-c", "--alpha", "5000", "--out", "ctrl", within=REFUSE_WITHIN)


def test_robustness_counts_unstable_runs_or_fails(cli: Cli) -> None:
    res = cli.run("robustness", "--alpha", "5000", "--runs", "3", "--duration", "2", "--out",
                  "rob", timeout=120)  # fmt: skip
    assert_clean_stderr(res)
    if res.code == 0:
        assert re.search(r"stable: 0/3\b", res.out), res
    else:
        assert res.code == 3 and len(res.errors) == 1, res
        assert TIME.search(res.message), res
        assert not (cli.root / "rob").exists(), res


def test_a_sweep_flags_and_counts_the_unstable_run(cli: Cli) -> None:
    res = succeeded(
        cli, "sweep", "--grid", "controller.alpha=60,5000", "--duration", "10", "--out", "s.csv"
    )
    header, rows = read_csv(cli.root / "s.csv")
    assert len(rows) == 2
    alpha = header.index("controller.alpha")
    status = header.index("diverged_at") if "diverged_at" in header else len(header) - 1
    by_alpha = {float(r[alpha]): r[status] for r in rows}

    def flagged(cell: str) -> bool:
        return cell.strip().lower() not in ("", "nan", "none", "ok", "false", "0")

    assert not flagged(by_alpha[60.0]), rows
    assert flagged(by_alpha[5000.0]), rows
    assert re.search(r"\b1 (diverged|failed|unstable)", res.out), res


@pytest.mark.parametrize("rate", ["0.5", "50", "300", "600"])
@pytest.mark.parametrize("command", ["simulate", "export-c", "sweep"])
def test_one_sample_rate_rule_for_simulate_and_export_c(cli: Cli, rate: str, command: str) -> None:
    argv = {
        "simulate": ("simulate", *SHORT, "--set", f"controller.sample_rate={rate}"),
        "export-c": ("export-c", "--sample-rate", rate, "--out", "ctrl"),
        "sweep": (
            "sweep",
            *SHORT,
            "--set",
            f"controller.sample_rate={rate}",
            "--grid",
            "reference.speed=0.04,0.05",
            "--out",
            "s.csv",
        ),
    }[command]
    refused(cli, *argv, fields=("sample_rate",), within=REFUSE_WITHIN)


@pytest.mark.parametrize("rate", ["0.5", "300"])
def test_a_swept_sample_rate_below_the_rule_is_a_failed_row(cli: Cli, rate: str) -> None:
    """Sweeping the rate: the rows below the rule fail with the reason, the others run."""
    res = succeeded(cli, "sweep", *SHORT, "--grid", f"controller.sample_rate=1000,{rate}",
                    "--out", "s.csv")  # fmt: skip
    assert re.search(r"\b1 diverged/failed", res.out), res
    header, rows = read_csv(cli.root / "s.csv")
    failure = {float(r[header.index("controller.sample_rate")]): r[header.index("failure")]
               for r in rows}  # fmt: skip
    assert failure[1000.0] == "" and "controller.sample_rate" in failure[float(rate)]


def test_a_sample_rate_above_the_rule_runs(cli: Cli) -> None:
    res = succeeded(cli, "simulate", *SHORT, "--set", "controller.sample_rate=1000")
    assert math.isfinite(strict_json(res.out)["vib_rms"])


@pytest.mark.parametrize("rate", ["0", "-5", "nan", "inf", "-inf"])
def test_testplan_rate_zero_is_refused_like_negative(cli: Cli, rate: str) -> None:
    refused(cli, "testplan", "--out", "p.csv", *TESTPLAN, f"--rate={rate}", fields=("rate",),
            within=REFUSE_WITHIN)  # fmt: skip


def names_column(message: str, column: str) -> bool:
    """Whether ``message`` names the log column as a word (``u`` is in many words)."""
    return re.search(rf"(?<![\w.]){column}(?!\w)", message) is not None


@pytest.mark.parametrize(
    ("column", "text"),
    [("u", "1e300"), ("drive_acc", "1e300"), ("drive_vel", "-1e300"), ("head_acc", "1e308")],
)
def test_identify_refuses_absurd_readings(
    cli: Cli, rig_logs: dict[str, Path], column: str, text: str
) -> None:
    poisoned_copy(rig_logs["rig16"], cli.root / "rig.csv", 5000, column, text)
    res = refused(cli, "identify", "rig.csv", "--out", "p.toml", "--report", "rep", timeout=120)
    assert names_column(res.message, column), res


@pytest.mark.parametrize(
    ("column", "text"),
    [("head_acc", "1e308"), ("drive_acc", "-1e308"), ("drive_vel", "1e308")],
)
def test_replay_refuses_absurd_readings(
    cli: Cli, rig_logs: dict[str, Path], column: str, text: str
) -> None:
    poisoned_copy(rig_logs["mems"], cli.root / "rig.csv", 700, column, text)
    res = refused(cli, "replay", "rig.csv", "--preset", "mems", "--out", "r.csv")
    assert names_column(res.message, column), res


def test_replay_output_is_strict_json(cli: Cli, rig_logs: dict[str, Path]) -> None:
    shutil.copy(rig_logs["mems"], cli.root / "rig.csv")
    res = succeeded(cli, "replay", "rig.csv", "--preset", "mems", "--out", "r.csv")
    summary = strict_json(res.out)
    side = strict_json((cli.root / "r.json").read_text())
    assert summary["samples"] == len(read_csv(cli.root / "rig.csv")[1])
    assert side["replay"]["samples"] == summary["samples"]


@pytest.mark.parametrize(
    "argv",
    [
        pytest.param(("simulate", *SHORT), id="continuous"),
        pytest.param(("simulate", *MEMS, *SHORT), id="mems"),
        pytest.param(("simulate", "--controller", "passive", *SHORT), id="passive"),
    ],
)
def test_simulate_prints_strict_json(cli: Cli, argv: tuple[str, ...]) -> None:
    res = succeeded(cli, *argv, "--out", "r.csv")
    metrics = strict_json(res.out)
    strict_json((cli.root / "r.json").read_text())
    assert all(v is None or math.isfinite(v) for v in metrics.values()), metrics


def test_analyze_json_is_strict_json(cli: Cli) -> None:
    res = succeeded(cli, "analyze", "--json", "a.json")
    strict_json((cli.root / "a.json").read_text())
    assert "stable: True" in res.out


# --------------------------------------------------------------------------------------------
# 5. Settings silently ignored
# --------------------------------------------------------------------------------------------

IGNORED_CASES = [
    pytest.param(("simulate", *SAMPLED, "--set", "sensors.head_acc_bias=0.5"),
                 ("sensors.head_acc_bias", "sensors.enabled"), id="offset-sensors-off-sampled"),
    pytest.param(("simulate", "--set", "sensors.head_acc_bias=0.5"),
                 ("sensors.head_acc_bias", "sensors.enabled"), id="offset-sensors-off-continuous"),
    pytest.param(("simulate", *MEMS, "--set", "sensors.enabled=false", "--set",
                  "sensors.drive_acc_bias=0.3"), ("sensors.drive_acc_bias", "sensors.enabled"),
                 id="offset-mems-sensors-off"),
    pytest.param(("simulate", "--set", "controller.delay=true"),
                 ("controller.delay", "controller.sample_rate"), id="delay-continuous"),
    pytest.param(("simulate", *MEMS, "--set", "faults.kind=spike", "--set", "faults.start=5"),
                 ("faults.start", "simulation.duration"), id="fault-after-the-end"),
    pytest.param(("simulate", *MEMS, "--duration", "2", "--set", "faults.kind=stuck", "--set",
                  "faults.start=2.5"), ("faults.start",), id="stuck-fault-after-the-end"),
    pytest.param(("simulate", "--set", "plant.linear=true", "--set", "plant.friction=coulomb"),
                 ("plant.friction", "plant.linear"), id="linear-with-friction-law"),
    pytest.param(("simulate", "--set", "plant.linear=true", "--set", "plant.d=0.5"),
                 ("plant.d", "plant.linear"), id="linear-with-dead-zone-width"),
    pytest.param(("simulate", *MEMS, "--set", "surface.amplitude=1e-5"),
                 ("surface.amplitude", "surface.profile"), id="amplitude-profile-none"),
    pytest.param(("simulate", *MEMS, "--set", "surface.file=plate.csv"),
                 ("surface.file", "surface.profile"), id="file-profile-none"),
    pytest.param(("simulate", "--controller", "passive", "--alpha", "30"),
                 ("controller.alpha", "controller.kind"), id="alpha-on-passive"),
    pytest.param(("simulate", "--controller", "passive", "--feedforward"),
                 ("controller.feedforward", "controller.kind"), id="feedforward-on-passive"),
    pytest.param(("simulate", "--controller", "passive", "--beta", "10"),
                 ("controller.beta", "controller.kind"), id="beta-on-passive"),
    pytest.param(("simulate", "--passive-input", "0.1"),
                 ("controller.passive_input", "controller.kind"), id="passive-input-on-paper"),
    pytest.param(("paper", "--beta", "1e12", "--out", "res"), ("controller.beta",),
                 id="paper-beta-1e12"),
    pytest.param(("simulate", *MEMS, "--solver", "reference"),
                 ("simulation.solver", "controller.sample_rate"), id="reference-solver-sampled"),
    pytest.param(("simulate", "--set", "simulation.reference_rtol=1e-8"),
                 ("simulation.reference_rtol", "simulation.solver"), id="rtol-with-rk4"),
    pytest.param(("simulate", *MEMS, "--set", "scan.lines=5"), ("scan.lines", "scan.pattern"),
                 id="lines-without-raster"),
    pytest.param(("simulate", *MEMS, "--set", "actuator.anti_windup=false"),
                 ("actuator.anti_windup",), id="anti-windup-without-limits"),
    pytest.param(("export-c", "--set", "faults.start=1.0", "--out", "ctrl"),
                 ("faults.start", "faults.kind"), id="export-c-fault-start"),
    pytest.param(("sweep", "--grid", "sensors.head_acc_bias=0,0.5", *SAMPLED, "--out", "s.csv"),
                 ("sensors.head_acc_bias", "sensors.enabled"), id="sweep-axis-has-no-effect"),
]  # fmt: skip
# (compare --set surface.rms is not here: its 'rough' scenario runs the random plate with it.)


@pytest.mark.parametrize(("argv", "names"), IGNORED_CASES)
def test_a_setting_that_cannot_take_effect_is_refused(
    cli: Cli, argv: tuple[str, ...], names: tuple[str, ...]
) -> None:
    res = refused(cli, *argv, fields=names, within=REFUSE_WITHIN)
    assert "allowed" in res.message, res


def test_an_ignored_setting_in_a_config_file_is_refused(cli: Cli) -> None:
    (cli.root / "cfg.toml").write_text("[sensors]\nhead_acc_bias = 0.5\n")
    refused(cli, "simulate", "--config", "cfg.toml", fields=("sensors.head_acc_bias",
                                                             "sensors.enabled"))  # fmt: skip


@pytest.mark.parametrize("preset", ["paper", "mems"])
def test_a_full_config_dump_is_accepted_back(cli: Cli, preset: str) -> None:
    """``scanvib config > my-rig.toml`` then ``--config my-rig.toml``: the README's workflow."""
    first = succeeded(cli, "config", "--preset", preset)
    (cli.root / "rig.toml").write_text(first.out)
    again = succeeded(cli, "config", "--preset", preset, "--config", "rig.toml")
    assert tomllib.loads(again.out) == tomllib.loads(first.out)
    res = succeeded(cli, "simulate", "--preset", preset, "--config", "rig.toml", *SHORT)
    strict_json(res.out)


@pytest.mark.parametrize(
    "argv",
    [
        pytest.param((*MEMS, "--set", "sensors.head_acc_bias=0.1"), id="offset-sensors-on"),
        pytest.param(("--controller", "passive", "--passive-input", "0.05"), id="passive-input"),
        pytest.param((*SAMPLED, "--set", "controller.delay=true"), id="delay-sampled"),
        pytest.param(
            (*MEMS, "--set", "faults.kind=spike", "--set", "faults.start=1.0"),
            id="fault-inside-the-run",
        ),
        pytest.param(
            (*SAMPLED, "--set", "surface.profile=sine", "--set", "surface.amplitude=1e-5"),
            id="amplitude-with-sine",
        ),
    ],
)
def test_a_setting_under_its_switch_is_accepted(cli: Cli, argv: tuple[str, ...]) -> None:
    res = succeeded(cli, "simulate", *argv, *SHORT)
    strict_json(res.out)


def test_testplan_honours_or_refuses_simulation_duration(cli: Cli) -> None:
    res = cli.run("testplan", "--out", "plan.csv", *TESTPLAN, "--set", "simulation.duration=20")
    if res.code == 0:
        assert_clean_stderr(res)
        _, rows = read_csv(cli.root / "plan.csv")
        assert float(rows[-1][0]) == pytest.approx(20.0, abs=2e-3)
        side = strict_json((cli.root / "plan.json").read_text())
        assert side["parameters"]["simulation"]["duration"] == 20.0
    else:
        assert res.code == 2 and len(res.errors) == 1, res
        assert "simulation.duration" in res.message, res
        assert not (cli.root / "plan.csv").exists()


def test_testplan_sidecar_records_the_plan_that_was_written(cli: Cli) -> None:
    succeeded(cli, "testplan", "--out", "plan.csv", *TESTPLAN, "--duration", "16")
    _, rows = read_csv(cli.root / "plan.csv")
    side = strict_json((cli.root / "plan.json").read_text())
    assert float(rows[-1][0]) == pytest.approx(16.0, abs=2e-3)
    recorded = side["parameters"].get("simulation", {}).get("duration", 16.0)
    assert recorded == pytest.approx(16.0)


# Every field whose effect depends on a switch, with a base where the switch is off and the
# switch the message must name. Derived from the parameter docs (README, params docstrings),
# not from scanvib.config.effect.
SWITCHED: list[tuple[str, str, tuple[str, ...], str]] = [
    *[(f"sensors.{k}", v, SAMPLED, "sensors.enabled") for k, v in (
        ("drive_acc_noise", "0.01"), ("head_acc_noise", "0.01"), ("drive_acc_bias", "0.1"),
        ("head_acc_bias", "0.1"), ("drive_acc_scale", "0.01"), ("head_acc_scale", "0.01"),
        ("drive_acc_lsb", "0.001"), ("head_acc_lsb", "0.001"), ("drive_acc_range", "20"),
        ("head_acc_range", "20"), ("drive_acc_rate", "500"), ("head_acc_rate", "500"),
        ("encoder_resolution", "1e-6"), ("calibrate_bias", "false"), ("seed", "3"),
        ("calibration_time", "0.2"),
    )],
    *[(f"controller.{k}", v, ("--controller", "passive"), "controller.kind") for k, v in (
        ("alpha", "30"), ("beta", "10"), ("T", "0.2"), ("feedforward", "true"),
    )],
    ("controller.passive_input", "0.1", (), "controller.kind"),
    *[(f"controller.{k}", v, (), "controller.sample_rate") for k, v in (
        ("delay", "true"), ("spike_threshold", "5"), ("stuck_samples", "10"),
        ("recover_samples", "5"), ("offset_tracking", "1.0"),
    )],
    ("simulation.solver", '"reference"', SAMPLED, "controller.sample_rate"),
    ("simulation.reference_rtol", "1e-8", (), "simulation.solver"),
    ("actuator.anti_windup", "false", SAMPLED, "actuator.u_max"),
    ("plant.friction", '"coulomb"', ("--set", "plant.linear=true"), "plant.linear"),
    ("plant.d", "0.5", ("--set", "plant.friction=coulomb"), "plant.friction"),
    *[(f"plant.{k}", v, (), "plant.friction") for k, v in (
        ("friction_static", "0.5"), ("friction_coulomb", "0.5"), ("friction_viscous", "0.5"),
        ("stick_velocity", "1e-3"),
    )],
    *[(f"surface.{k}", v, SAMPLED, "surface.profile") for k, v in (
        ("normal_load", "5"), ("length", "2"), ("amplitude", "1e-5"), ("wavelength", "1e-2"),
        ("rms", "1e-5"), ("correlation_length", "1e-3"), ("seed", "4"), ("bump_height", "1e-5"),
        ("bump_width", "1e-3"), ("bump_spacing", "0.02"), ("step_height", "1e-5"),
        ("file", '"plate.csv"'),
    )],
    ("surface.amplitude", "1e-5", (*SAMPLED, "--set", "surface.profile=random"),
     "surface.profile"),
    *[(f"scan.{k}", v, SAMPLED, "scan.pattern") for k, v in (
        ("lines", "5"), ("line_length", "0.1"), ("dwell", "0.5"), ("return_speed", "0.1"),
    )],
    *[(f"faults.{k}", v, SAMPLED, "faults.kind") for k, v in (
        ("signal", '"drive_acc"'), ("start", "1.0"), ("duration", "0.2"), ("magnitude", "10"),
    )],
    ("faults.duration", "0.3", (*SAMPLED, "--set", "faults.kind=spike", "--set",
                                "faults.start=1.0"), "faults.kind"),
    ("faults.magnitude", "10", (*SAMPLED, "--set", "faults.kind=stuck", "--set",
                                "faults.start=1.0"), "faults.kind"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("key", "value", "base", "switch"),
    [pytest.param(k, v, b, s, id=f"{k}|{s}|{' '.join(b[1::2]) or 'default'}")
     for k, v, b, s in SWITCHED],
)  # fmt: skip
def test_every_switched_setting_is_refused_while_its_switch_is_off(
    cli: Cli, key: str, value: str, base: tuple[str, ...], switch: str
) -> None:
    refused(cli, "simulate", *SHORT, *base, "--set", f"{key}={value}", fields=(key, switch))


# --------------------------------------------------------------------------------------------
# 6. TOML injection through --set
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("item", "field_name"),
    [
        pytest.param("plant.d=2\nplant.ks_ms=5", "plant.d", id="newline-second-key"),
        pytest.param("plant.d=2\n[controller]\nbeta = 5", "plant.d", id="newline-table"),
        pytest.param("plant.d=2\r\nplant.ks_ms=5", "plant.d", id="crlf-second-key"),
        pytest.param('controller.kind="paper"\nplant.d=5', "controller.kind", id="string-then-key"),
        pytest.param("controller.kind=paper\nplant.d=5", "controller.kind", id="bare-then-key"),
        pytest.param("plant.d=2 plant.ks_ms=5", "plant.d", id="space-second-key"),
        pytest.param("plant.d=[2, 3]", "plant.d", id="array"),
        pytest.param("plant.d={x = 1}", "plant.d", id="inline-table"),
        pytest.param("plant.d=", "plant.d", id="empty"),
        pytest.param("plant.d=2\x00", "plant.d", id="nul"),
    ],
)
def test_a_set_value_is_one_toml_value_or_refused(cli: Cli, item: str, field_name: str) -> None:
    refused(cli, "config", "--set", item, fields=(field_name,))


@pytest.fixture(scope="module")
def default_config_text() -> str:
    sink = io.StringIO()
    with contextlib.redirect_stdout(sink):
        assert main(["config"]) == 0
    return sink.getvalue()


#: Keys whose value does not switch any other key on or off.
SET_KEYS = ("plant.ks_ms", "plant.d", "controller.beta", "reference.speed",
            "simulation.save_every", "simulation.divergence_bound")  # fmt: skip
SPECIAL_VALUES = (
    "2\nplant.ks_ms=5", "1e308", "1e309", "inf", "-inf", "nan", "+nan", "0x10", "0o17", "0b11",
    "1_000", "1__0", "3 # note", "3 #", "'3'", '"3"', "true", "[1]", "{a=1}", "2026-12-16",
    "12:00:00", "-0.0", "+5", "5.", ".5", "5e", "1e-320", "9" * 40, "2\r", "2\t", "2 3", "=3",
    "\u00a0 2", "٣", "\ufeff2", "2\x7f", "\\n",
)  # fmt: skip


def expected_value(text: str) -> tuple[bool, Any]:
    """(is one value, that value) for a numeric key, decided without scanvib.

    One TOML value (tomllib), or else bare text read as a number the way a
    named flag's text is (Python's ``float``); anything else is not a value.
    """
    try:
        doc = tomllib.loads(f"v = {text}")
    except tomllib.TOMLDecodeError:
        try:
            return True, float(text)
        except ValueError:
            return False, None
    return set(doc) == {"v"}, doc.get("v")


@settings(max_examples=80, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    key=st.sampled_from(SET_KEYS),
    text=st.one_of(
        st.sampled_from(SPECIAL_VALUES),
        st.text(max_size=12),
        st.floats(allow_nan=True, allow_infinity=True).map(repr),
        st.integers(min_value=-(10**30), max_value=10**30).map(str),
        st.lists(st.sampled_from(list("0123456789.eE+-_ x#\n\"'[]{}=")), max_size=10).map("".join),
    ),
)
def test_property_set_values_parse_to_one_value_or_are_refused(
    cli: Cli, default_config_text: str, key: str, text: str
) -> None:
    res = cli.run("config", "--set", f"{key}={text}")
    assert "Traceback" not in res.err, res
    assert not stray_stderr(res.err), res
    if res.code != 0:
        assert res.code == 2 and len(res.errors) == 1, res
        assert res.out == "", res
        return
    one, value = expected_value(text.strip())
    assert one, f"{text!r} is not one TOML value, yet it was accepted\n{res}"
    section, name = key.split(".")
    base, new = tomllib.loads(default_config_text), tomllib.loads(res.out)
    printed = new[section][name]
    assert not isinstance(printed, str), (printed, value, res)
    if isinstance(value, str):  # a quoted numeral, converted like a flag's text
        value = float(value)
    if isinstance(value, int | float) and not isinstance(value, bool):
        assert float(printed) == float(value), (printed, value, res)
    else:
        assert printed == value, (printed, value, res)
    for sec, entries in base.items():
        for k, v in entries.items():
            if (sec, k) != (section, name):
                assert sec in new and k in new[sec], f"{sec}.{k} disappeared\n{res}"
                same = new[sec][k] == v or (
                    isinstance(v, float) and math.isnan(v) and math.isnan(new[sec][k])
                )
                assert same, f"{sec}.{k} changed from {v!r} to {new[sec][k]!r}\n{res}"


# --------------------------------------------------------------------------------------------
# 7. False alarms of the fault detection
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "argv",
    [
        pytest.param(("--set", "sensors.enabled=false"), id="ideal-sensors"),
        pytest.param(
            ("--set", "sensors.drive_acc_noise=0", "--set", "sensors.head_acc_noise=0"),
            id="quantized-noise-free",
        ),
        pytest.param(
            (
                "--set",
                "sensors.drive_acc_noise=0",
                "--set",
                "sensors.head_acc_noise=0",
                "--set",
                "sensors.drive_acc_lsb=0.05",
                "--set",
                "sensors.head_acc_lsb=0.05",
            ),
            id="coarse-quantized",
        ),
        pytest.param(
            (
                "--set",
                "sensors.drive_acc_noise=0",
                "--set",
                "sensors.head_acc_noise=0",
                "--set",
                "sensors.drive_acc_range=0.4",
                "--set",
                "sensors.head_acc_range=0.4",
            ),
            id="clipped-at-rest",
        ),
        pytest.param(
            (
                "--set",
                "sensors.calibrate_bias=false",
                "--set",
                "sensors.drive_acc_noise=0",
                "--set",
                "sensors.head_acc_noise=0",
            ),
            id="noise-free-uncalibrated",
        ),
        pytest.param((), id="mems-as-is"),
    ],
)
def test_no_fault_flags_without_a_fault(cli: Cli, argv: tuple[str, ...]) -> None:
    succeeded(cli, "simulate", *MEMS, *argv, *SHORT, "--out", "r.csv")
    header, rows = read_csv(cli.root / "r.csv")
    assert "fault" in header
    flags = [float(r[header.index("fault")]) for r in rows]
    assert sum(f != 0.0 for f in flags) == 0, f"{sum(f != 0 for f in flags)} of {len(flags)}"


def test_replay_of_ideal_readings_raises_no_fault(cli: Cli) -> None:
    succeeded(cli, "simulate", *MEMS, "--set", "sensors.enabled=false", *SHORT, "--log", "rig.csv")
    res = succeeded(cli, "replay", "rig.csv", *MEMS, "--out", "r.csv")
    assert strict_json(res.out)["fault_fraction"] == 0.0


# --------------------------------------------------------------------------------------------
# 8. Misleading messages
# --------------------------------------------------------------------------------------------

NUMBER = r"[-+]?\d+(?:\.\d*)?(?:e[-+]?\d+)?"


def minimum_in(message: str) -> float:
    match = re.search(rf"allowed:\s*>=?\s*({NUMBER})", message)
    assert match, message
    return float(match.group(1))


def test_testplan_gives_the_real_minimum_duration_once(cli: Cli) -> None:
    res = refused(cli, "testplan", "--out", "plan.csv", *TESTPLAN, "--duration", "10",
                  fields=("duration",))  # fmt: skip
    shortest = minimum_in(res.message)
    # every try below the minimum is told the same minimum (the issue: 13.2, 14.5, 15.2, ...)
    for tried in (0.5 * (10 + shortest), 0.99 * shortest):
        res = refused(cli, "testplan", "--out", "plan.csv", *TESTPLAN, "--duration",
                      f"{tried:.6g}", fields=("duration",))  # fmt: skip
        assert minimum_in(res.message) == shortest, res
    succeeded(cli, "testplan", "--out", "plan.csv", *TESTPLAN, "--duration", f"{shortest}")
    _, rows = read_csv(cli.root / "plan.csv")
    assert float(rows[-1][0]) == pytest.approx(shortest, abs=2e-3)


def test_testplan_minimum_holds_for_other_limits(cli: Cli) -> None:
    limits = ("--u-max", "2", "--speed-max", "0.05", "--set", "plant.bt_mt=0.8")
    res = refused(cli, "testplan", "--out", "plan.csv", *limits, "--duration", "5",
                  fields=("duration",))  # fmt: skip
    shortest = minimum_in(res.message)
    succeeded(cli, "testplan", "--out", "plan.csv", *limits, "--duration", f"{shortest}")


def test_replay_accepts_a_log_with_a_utf8_bom(cli: Cli, rig_logs: dict[str, Path]) -> None:
    text = rig_logs["mems"].read_text(encoding="utf-8")
    (cli.root / "rig.csv").write_text("\ufeff" + text, encoding="utf-8")
    res = succeeded(cli, "replay", "rig.csv", *MEMS, "--out", "r.csv")
    assert strict_json(res.out)["samples"] == len(text.strip().splitlines()) - 1


def test_open_loop_input_with_a_utf8_bom_is_accepted(cli: Cli) -> None:
    write_plan(cli.root / "plan.csv", seconds=1.5, bom=True)
    res = succeeded(cli, "simulate", "--controller", "open-loop", "--input", "plan.csv",
                    "--set", "simulation.window_start=0.5")  # fmt: skip
    strict_json(res.out)


def test_sweep_samples_with_a_utf8_bom_are_accepted(cli: Cli) -> None:
    (cli.root / "designs.csv").write_text("\ufeffcontroller.beta\n10\n20\n", encoding="utf-8")
    res = succeeded(cli, "sweep", *SHORT, "--samples", "designs.csv", "--out", "s.csv")
    _, rows = read_csv(cli.root / "s.csv")
    assert len(rows) == 2, res


def test_a_bom_log_is_refused_only_for_real_reasons(cli: Cli) -> None:
    write_log(cli.root / "rig.csv", n=50, bom=True)  # too few rows, BOM or not
    res = refused(cli, "replay", "rig.csv", "--out", "r.csv", fields=("rig.csv",))
    assert "no column" not in res.message, res


@pytest.mark.parametrize(
    "argv",
    [
        pytest.param(("simulate", "--duration", "1"), id="simulate-1"),
        pytest.param(("simulate", "--duration", "0.5"), id="simulate-0.5"),
        pytest.param(("paper", "--duration", "1", "--out", "res"), id="paper"),
        pytest.param(
            ("sweep", "--grid", "simulation.duration=0.5,3", "--out", "s.csv"), id="sweep"
        ),
    ],
)
def test_a_short_duration_says_what_to_change(cli: Cli, argv: tuple[str, ...]) -> None:
    res = refused(cli, *argv, fields=("simulation.window_start",), within=REFUSE_WITHIN)
    # what to change: a longer run or an earlier window (the field the user never set)
    assert "simulation.duration" in res.message or "--duration" in res.message, res
    assert "allowed" in res.message, res


def test_a_step_longer_than_the_run_names_both_fields(cli: Cli) -> None:
    refused(cli, "simulate", "--dt", "5", fields=("simulation.dt", "simulation.duration"))


# --------------------------------------------------------------------------------------------
# 9. Concurrency and leftovers
# --------------------------------------------------------------------------------------------


def test_a_second_sweep_on_a_locked_out_is_refused(cli: Cli) -> None:
    # 8 long runs, one per chunk: the first sweep is busy for seconds, chunk by chunk. (It is
    # left to finish: a Ctrl-C to a process in a parallel numba kernel can crash at exit.)
    argv = ["sweep", "--grid", "controller.beta=10:160:8", "--duration", "20",
            "--chunk-size", "1", "--out", "s.csv"]  # fmt: skip
    before = set(snapshot(cli.root))
    proc = subprocess.Popen(
        [sys.executable, "-m", "scanvib", *argv], cwd=cli.root,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 90
        while set(snapshot(cli.root)) == before and proc.poll() is None:
            assert time.monotonic() < deadline, "the first sweep wrote nothing in 90 s"
            time.sleep(0.02)
        assert proc.poll() is None, "the first sweep finished before the second could start"
        second = cli.run(*argv)
        still_running = proc.poll() is None
        out, err = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert still_running, "the first sweep ended while the second ran; make it longer"
    assert second.code == 2, second
    assert len(second.errors) == 1 and "Traceback" not in second.err, second
    assert not stray_stderr(second.err), second
    assert "s.csv" in second.message, second
    # the first sweep was not disturbed by the second: complete, counted, nothing left over
    assert proc.returncode == 0, err
    assert "Traceback" not in err and not stray_stderr(err), err
    _, rows = read_csv(cli.root / "s.csv")
    assert len(rows) == 8
    match = re.search(r"\b(\d+) runs\b", out)
    assert match and int(match.group(1)) == len(rows), out
    assert not (cli.root / "s.csv.parts").exists()
    assert sorted(snapshot(cli.root)) == ["s.csv", "s.json"], sorted(snapshot(cli.root))


def test_a_resumed_sweep_reports_the_rows_it_wrote(
    cli: Cli, monkeypatch: pytest.MonkeyPatch
) -> None:
    import scanvib.tuning.sweep as sweep

    argv = ("sweep", *SHORT, "--grid", "controller.beta=10:160:7", "--chunk-size", "2",
            "--out", "s.csv")  # fmt: skip
    real = sweep.compute_chunk
    calls = {"n": 0}

    def interrupted(*args: Any, **kwargs: Any) -> Any:
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(sweep, "compute_chunk", interrupted)
    first = cli.run(*argv)
    assert first.code == 130, first
    assert "Traceback" not in first.err, first
    monkeypatch.setattr(sweep, "compute_chunk", real)
    second = succeeded(cli, *argv)
    _, rows = read_csv(cli.root / "s.csv")
    assert len(rows) == 7
    match = re.search(r"wrote (\d+) runs", second.out)
    assert match and int(match.group(1)) == len(rows), second
    assert re.search(r"\b2 chunks resumed", second.out), second
    third = succeeded(cli, *argv)
    assert re.search(r"\b7 runs\b", third.out), third


@pytest.mark.parametrize(
    "argv",
    [
        pytest.param(("paper", "--out", "new/res", "--alpha", "5000"), id="paper-unstable"),
        pytest.param(
            ("identify", "short.csv", "--out", "new/p.toml", "--report", "rep/deep"),
            id="identify-short-log",
        ),
        pytest.param(
            ("identify", "nan.csv", "--out", "new/p.toml", "--report", "rep"), id="identify-nan-log"
        ),
        pytest.param(
            ("identify", "flat.csv", "--out", "new/p.toml", "--report", "rep/deep"),
            id="identify-fit-fails",
        ),
        pytest.param(
            ("identify", "missing.csv", "--out", "new/p.toml", "--report", "rep"),
            id="identify-missing-log",
        ),
        pytest.param(("export-c", "--sample-rate", "100", "--out", "new/ctrl"), id="export-c"),
        pytest.param(("compare", "--method", "nonsense", "--out", "new/cmp"), id="compare"),
        pytest.param(("experiment", "--seeds", "0", "--out", "new/exp"), id="experiment"),
        pytest.param(("robustness", "--runs", "0", "--out", "new/rob"), id="robustness"),
        pytest.param(("analyze", "--out", "new/an", "--q-z", "-1"), id="analyze"),
        pytest.param(
            ("testplan", "--out", "new/p.csv", *TESTPLAN, "--duration", "5"), id="testplan"
        ),
        pytest.param(("tune", "--out", "new/d.toml", "--alpha-range", "5:1"), id="tune"),
        pytest.param(("sweep", "--grid", "controller.beta=10,x", "--out", "new/s.csv"), id="sweep"),
        pytest.param(("simulate", "--out", "new/r.csv", "--beta", "-1"), id="simulate"),
    ],
)
def test_a_failed_command_leaves_no_empty_folders(cli: Cli, argv: tuple[str, ...]) -> None:
    write_log(cli.root / "short.csv", n=50)
    write_log(cli.root / "nan.csv", poison={(120, 3): "nan"})
    write_log(cli.root / "flat.csv", n=3000)  # readable, but no ring-down to fit
    status = 3 if "5000" in argv else 2
    refused(cli, *argv, status=status, timeout=120)


#: The plant behind ``rig_logs["rig16"]`` (the paper's, Table 2) and the accuracy the README
#: promises for identification (2% k_s/m_s, 15% c_s/m_s, 20% d, 5% b_t/m_t and c_t/m_t).
TRUE_PLANT = {"bt_mt": (0.55, 0.05), "ct_mt": (0.55, 0.05), "ks_ms": (2518.0, 0.02),
              "cs_ms": (1.88, 0.15), "d": (0.9, 0.20)}  # fmt: skip


@pytest.mark.parametrize(
    "name",
    [
        pytest.param("rig.csv", id="plain-name"),
        # a log name that would open a second [controller] table in a naive TOML header
        pytest.param("rig\n[controller]\nbeta = 1\n.csv", id="name-with-a-table"),
    ],
)
def test_identify_writes_a_toml_scanvib_can_load(
    cli: Cli, rig_logs: dict[str, Path], name: str
) -> None:
    shutil.copy(rig_logs["rig16"], cli.root / name)
    report = ("--report", "rep") if name == "rig.csv" else ()  # figures: matplotlib, no warnings
    succeeded(cli, "identify", name, *MEMS, "--out", "p.toml", *report, timeout=240)
    assert not report or (cli.root / "rep/report.md").is_file()
    for path in (cli.root / "rep").glob("*.json") if report else ():
        strict_json(path.read_text())
    text = (cli.root / "p.toml").read_text()
    tomllib.loads(text)  # a duplicate [controller] table is a TOMLDecodeError
    # the README's workflow: every command takes the file, on the default preset
    loaded = succeeded(cli, "config", "--config", "p.toml")
    config = tomllib.loads(loaded.out)
    for key, (truth, tolerance) in TRUE_PLANT.items():
        assert config["plant"][key] == pytest.approx(truth, rel=tolerance), (key, config)
    assert config["controller"]["beta"] == 160.0  # the design, not a value from a file name
    rep = succeeded(cli, "replay", name, "--config", "p.toml", "--out", "r.csv")
    strict_json(rep.out)


def test_no_raw_warnings_from_a_short_analysis(cli: Cli) -> None:
    res = succeeded(cli, "analyze", "--alpha", "500", "--T", "0.02", "--json", "a.json")
    assert not res.leaked


# --------------------------------------------------------------------------------------------
# 10. Honest uncertainty: replay without a standstill
# --------------------------------------------------------------------------------------------


def test_replay_without_a_standstill_warns(cli: Cli) -> None:
    write_log(cli.root / "moving.csv", n=600, standstill=False)
    res = succeeded(cli, "replay", "moving.csv", *MEMS, "--out", "r.csv")
    assert res.warnings, f"no '{WARNING}' line\n{res}"
    assert any(re.search(r"standstill|offset|calibrat", w) for w in res.warnings), res
    strict_json(res.out)


def test_replay_of_an_uncalibrated_mems_log_warns(cli: Cli) -> None:
    succeeded(cli, "simulate", *MEMS, "--set", "sensors.calibrate_bias=false", *SHORT,
              "--set", "controller.offset_tracking=0", "--log", "rig.csv")  # fmt: skip
    res = succeeded(cli, "replay", "rig.csv", *MEMS, "--set", "sensors.calibrate_bias=true",
                    "--out", "r.csv")  # fmt: skip
    # the drive moves from the first sample: no standstill to take offsets from
    assert any(re.search(r"standstill|offset|calibrat", w) for w in res.warnings), res


# --------------------------------------------------------------------------------------------
# Properties: random log contents
# --------------------------------------------------------------------------------------------

POISON = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["1e308", "-1e308", "1e300", "1e-320", "nan", "inf", "-inf", "", " ", "x",
                     "1,2", '"3"', "0x10", "1e", "٣", "\ufeff1", "1e309", "NaN", "Infinity"]),
    st.text(max_size=6),
)  # fmt: skip
HEADERS = st.one_of(
    st.just(list(LOG_HEADER)),
    st.permutations(list(LOG_HEADER)),
    st.lists(st.sampled_from([*LOG_HEADER, "drive_pos", "extra", "", " t", "T", "\ufefft"]),
             min_size=1, max_size=7),
)  # fmt: skip


@st.composite
def log_files(draw: st.DrawFn) -> bytes:
    header = draw(HEADERS)
    n = draw(st.sampled_from([0, 1, 99, 100, 101, 150]))
    h = draw(st.sampled_from([1e-3, 2.5e-4, 1e-9, 1.0, 1e3, 1e-300]))
    data = log_arrays(n=max(n, 2), h=h, seed=draw(st.integers(0, 3)))[:n]
    width = len(header)
    if width != data.shape[1]:
        data = np.resize(data, (n, width)) if n else np.zeros((0, width))
    poison = draw(st.dictionaries(
        st.tuples(st.integers(0, max(n - 1, 0)), st.integers(0, max(width - 1, 0))),
        POISON, max_size=3,
    ))  # fmt: skip
    if draw(st.booleans()):  # a few rows shuffled: time that does not increase
        data = data.copy()
        if n > 10:
            data[[3, 7]] = data[[7, 3]]
    text = table_text(header, data, poison)
    prefix = draw(st.sampled_from(["", "\ufeff", "# comment\n", "\n\n"]))
    newline = draw(st.sampled_from(["\n", "\r\n"]))
    return (prefix + text.replace("\n", newline)).encode("utf-8")


def _check_log_outcome(res: Outcome, folder: Path) -> None:
    assert "Traceback" not in res.err, res
    assert not stray_stderr(res.err), res
    assert not res.leaked, res
    if res.code == 0:
        strict_json(res.out)
        strict_json((folder / "r.json").read_text())
    else:
        assert res.code == 2 and len(res.errors) == 1, res
        assert not (folder / "r.csv").exists() and not (folder / "r.json").exists(), res


@settings(max_examples=60, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                   HealthCheck.too_slow,
                                                   HealthCheck.data_too_large])  # fmt: skip
@given(content=log_files())
def test_property_random_logs_replay_or_one_line(cli: Cli, content: bytes) -> None:
    folder = cli.root / f"case-{hashlib.sha256(content).hexdigest()[:12]}"
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir()
    (folder / "log.csv").write_bytes(content)
    res = cli.run("replay", str(folder / "log.csv"), *MEMS, "--out", str(folder / "r.csv"),
                  timeout=60)  # fmt: skip
    _check_log_outcome(res, folder)
    assert (folder / "log.csv").read_bytes() == content


@settings(max_examples=40, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(content=st.one_of(st.binary(max_size=300), st.text(max_size=300).map(str.encode)))
def test_property_arbitrary_bytes_as_a_log_are_one_line(cli: Cli, content: bytes) -> None:
    folder = cli.root / f"case-{hashlib.sha256(content).hexdigest()[:12]}"
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir()
    (folder / "log.csv").write_bytes(content)
    for argv in (
        ("replay", str(folder / "log.csv"), "--out", str(folder / "r.csv")),
        ("identify", str(folder / "log.csv"), "--out", str(folder / "p.toml")),
    ):
        res = cli.run(*argv, timeout=60)
        assert res.code == 2 and len(res.errors) == 1, res  # never enough rows to be a log
        assert "Traceback" not in res.err and not stray_stderr(res.err), res
    assert sorted(p.name for p in folder.iterdir()) == ["log.csv"]


@settings(max_examples=40, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(content=st.one_of(st.binary(max_size=200), st.text(max_size=200).map(str.encode)))
def test_property_arbitrary_bytes_as_a_config_are_one_line(cli: Cli, content: bytes) -> None:
    path = cli.root / f"cfg-{hashlib.sha256(content).hexdigest()[:12]}.toml"
    path.write_bytes(content)
    res = cli.run("config", "--config", str(path))
    assert "Traceback" not in res.err and not stray_stderr(res.err), res
    if res.code == 0:
        tomllib.loads(res.out)
    else:
        assert res.code == 2 and len(res.errors) == 1, res
    assert path.read_bytes() == content


# --------------------------------------------------------------------------------------------
# The harness can fail: each of its checks catches what it is there for
# --------------------------------------------------------------------------------------------


def fake_main(monkeypatch: pytest.MonkeyPatch, body: Any) -> None:
    """Replace the ``main`` the harness calls by ``body`` (scanvib itself is not involved)."""
    monkeypatch.setattr(sys.modules[__name__], "main", body)


def test_harness_catches_a_leaked_warning(cli: Cli, monkeypatch: pytest.MonkeyPatch) -> None:
    def noisy(argv: Any) -> int:
        warnings.warn("overflow encountered in exp", RuntimeWarning, stacklevel=1)
        return 0

    fake_main(monkeypatch, noisy)
    res = cli.run("config")
    assert res.code == 0 and len(res.leaked) == 1 and "RuntimeWarning" in res.leaked[0]


def test_harness_catches_an_uncaught_exception(cli: Cli, monkeypatch: pytest.MonkeyPatch) -> None:
    def broken(argv: Any) -> int:
        raise OSError("File name too long")

    fake_main(monkeypatch, broken)
    res = cli.run("config")
    assert res.code == 1 and "Traceback" in res.err and "OSError" in res.err


def test_harness_catches_leftovers(cli: Cli, monkeypatch: pytest.MonkeyPatch) -> None:
    populate(cli.root, {"cfg.toml": "cfg"})

    def sloppy(argv: Any) -> int:
        (cli.root / "empty").mkdir()
        (cli.root / "cfg.toml").write_text("[plant]\nd = 0.1\n")
        print(f"{ERROR} nope", file=sys.stderr)
        return 2

    fake_main(monkeypatch, sloppy)
    with pytest.raises(AssertionError, match=r"new: \['empty'\].*changed: \['cfg.toml'\]"):
        refused(cli, "config")


def test_harness_catches_two_error_lines(cli: Cli, monkeypatch: pytest.MonkeyPatch) -> None:
    def chatty(argv: Any) -> int:
        print(f"{ERROR} one\n{ERROR} two", file=sys.stderr)
        return 2

    fake_main(monkeypatch, chatty)
    with pytest.raises(AssertionError, match="exactly one"):
        refused(cli, "config")


def test_harness_guard_stops_a_runaway_allocation(
    cli: Cli, monkeypatch: pytest.MonkeyPatch
) -> None:
    def greedy(argv: Any) -> int:
        np.ones(int(2 * GUARD_HEADROOM / 8))  # more than the guard allows
        return 0

    fake_main(monkeypatch, greedy)
    res = cli.run("config", timeout=30)
    assert res.code == 1 and "MemoryError" in res.err, res


def test_harness_guard_stops_a_hang(cli: Cli, monkeypatch: pytest.MonkeyPatch) -> None:
    def hang(argv: Any) -> int:
        while True:
            time.sleep(0.01)

    fake_main(monkeypatch, hang)
    res = cli.run("config", timeout=0.3)
    assert res.code == 1 and "TimeoutError" in res.err and res.seconds < 5, res


# --------------------------------------------------------------------------------------------
# Bookkeeping: the suite is as large as the issue requires
# --------------------------------------------------------------------------------------------


def test_the_suite_has_at_least_140_cases(request: pytest.FixtureRequest) -> None:
    items = [i for i in request.session.items if getattr(i, "module", None) is request.module]
    if len(items) < 50:  # a selection (-k, a single test) was run: nothing to count
        return
    assert len(items) >= 140, len(items)

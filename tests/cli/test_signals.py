"""Signals from the first instruction (issue 23, class 5): Ctrl-C and SIGTERM at any moment.

Real processes of the console script get SIGINT at fixed times after they
start (in the imports, in the argument parsing, in the run) and twice in
quick succession during a sweep: every one ends with exit 130 (143 for
SIGTERM), one ``scanvib: interrupted`` (``terminated``) line, no traceback
and nothing half-written. The phase logic of :mod:`scanvib_launch` is also
checked in-process, without installing any handler.
"""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

import scanvib_launch as launch

SCRIPT = Path(sys.executable).parent / "scanvib"
#: A run of a few seconds (600 s simulated) that writes a CSV and its sidecar: every signal
#: below comes while it runs.
SIMULATE = ("simulate", "--duration", "600", "--set", "simulation.save_every=100",
            "--out", "run.csv")  # fmt: skip
#: A sweep of 200 runs in chunks of 2 (several seconds): it writes chunk files as it goes.
SWEEP = ("sweep", "--grid", "controller.beta=100:200:200", "--chunk-size", "2", "--duration",
         "10", "--out", "grid.csv")  # fmt: skip


def command() -> list[str]:
    """The installed console script (``python -m scanvib`` where there is none)."""
    return [str(SCRIPT)] if SCRIPT.exists() else [sys.executable, "-m", "scanvib"]


def handlers_installed(pid: int) -> bool:
    """Whether process ``pid`` runs :func:`scanvib_launch.install`'s handlers yet.

    Python itself catches SIGINT from its first instruction, never SIGTERM: a
    caught SIGTERM (``SigCgt`` in ``/proc``) is scanvib's handler. Before it, the
    process is still in the interpreter's own start-up, which on a loaded
    machine can outlast the earliest times below; the guarantee starts at the
    console script's first instruction.
    """
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:  # gone already, or no /proc: nothing to wait for
        return True
    caught = next(line for line in status.splitlines() if line.startswith("SigCgt:"))
    return bool(int(caught.split()[1], 16) & (1 << (signal.SIGTERM - 1)))


def interrupt(
    cwd: Path, argv: tuple[str, ...], at: float, again: float | None = None,
    signum: int = signal.SIGINT,
) -> tuple[int, str]:  # fmt: skip
    """Start ``scanvib ARGV`` in ``cwd``; send ``signum`` ``at`` s after the start (and again
    ``again`` s later); its exit status and stderr."""
    env = {**os.environ, "MPLBACKEND": "Agg"}
    start = time.monotonic()
    proc = subprocess.Popen(
        [*command(), *argv], cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True,
    )  # fmt: skip
    time.sleep(max(0.0, at - (time.monotonic() - start)))
    while not handlers_installed(proc.pid) and time.monotonic() - start < 5.0:
        time.sleep(0.002)  # still in Python's own start-up (a loaded machine)
    proc.send_signal(signum)
    if again is not None:
        time.sleep(again)
        if proc.poll() is None:
            proc.send_signal(signum)
    _, err = proc.communicate(timeout=120)
    return proc.returncode, err


def assert_clean_interrupt(code: int, err: str, word: str = "interrupted") -> None:
    """Exit 128 + signal, one ``scanvib: WORD`` line, no traceback, nothing else."""
    status = 143 if word == "terminated" else 130
    lines = [line for line in err.splitlines() if line.strip()]
    assert "Traceback" not in err and "Exception ignored" not in err, err
    assert code == status, f"exit {code}\n{err}"
    assert len(lines) == 1 and lines[0].startswith(f"scanvib: {word}"), err


def assert_nothing_half_written(cwd: Path, outputs: tuple[str, ...]) -> None:
    """No temporary file; each output there is complete (a CSV with its header and rows)."""
    leftovers = [p.name for p in cwd.rglob("*") if p.name.endswith(".tmp")]
    assert not leftovers, leftovers
    for name in outputs:
        path = cwd / name
        if path.exists():
            with path.open(newline="") as handle:
                rows = list(csv.reader(row for row in handle if not row.startswith("#")))
            assert len(rows) > 1 and all(len(r) == len(rows[0]) for r in rows), name


@pytest.mark.parametrize("at", [0.05, 0.1, 0.2, 0.4, 0.7])
@pytest.mark.parametrize("argv", [SIMULATE, SWEEP], ids=["simulate", "sweep"])
def test_ctrl_c_at_any_moment_is_one_line_and_exit_130(
    tmp_path: Path, argv: tuple[str, ...], at: float
) -> None:
    code, err = interrupt(tmp_path, argv, at)
    assert_clean_interrupt(code, err)
    assert_nothing_half_written(tmp_path, ("run.csv", "grid.csv"))


def test_ctrl_c_during_start_up_says_nothing_was_written(tmp_path: Path) -> None:
    """The handler is in place before numba, NumPy and the rooms are imported."""
    code, err = interrupt(tmp_path, SIMULATE, 0.05)
    assert_clean_interrupt(code, err)
    assert "nothing was written" in err, err
    assert not list(tmp_path.iterdir())


def test_a_second_ctrl_c_early_in_a_sweep_is_no_traceback(tmp_path: Path) -> None:
    for at, gap in ((0.6, 0.05), (1.5, 0.05), (2.0, 0.3)):
        folder = tmp_path / f"at{at}"  # a fresh sweep each time (not a resumed one)
        folder.mkdir()
        code, err = interrupt(folder, SWEEP, at, again=gap)
        assert_clean_interrupt(code, err)
        assert_nothing_half_written(folder, ("grid.csv",))


def test_a_signal_while_a_finished_command_exits_keeps_its_status(tmp_path: Path) -> None:
    """After the outcome is printed, a signal ends the exit at once with that outcome's
    status (never -2 from Python's own shutdown)."""
    script = textwrap.dedent(
        """
        import os, signal, sys, threading, time
        import scanvib_launch as launch
        def late():  # a thread the exit waits for: the signal comes once main returned
            while launch._STATE.phase != launch.DONE:
                time.sleep(0.01)
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.5)
        threading.Thread(target=late).start()
        sys.exit(launch.main(["config", "--set", "plant.d=0.5"]))
        """
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=60)  # fmt: skip
    assert done.returncode == 0, done
    assert "d = 0.5" in done.stdout and "Traceback" not in done.stderr, done
    assert done.stderr.strip() == "scanvib: interrupted while exiting; the command had finished"


def test_sigterm_ends_a_command_like_ctrl_c_with_143(tmp_path: Path) -> None:
    for at in (0.05, 1.0):
        code, err = interrupt(tmp_path, SIMULATE, at, signum=signal.SIGTERM)
        assert_clean_interrupt(code, err, word="terminated")
        assert_nothing_half_written(tmp_path, ("run.csv",))


def test_the_handlers_are_in_place_within_moments_of_the_start(tmp_path: Path) -> None:
    proc = subprocess.Popen([*command(), *SIMULATE], cwd=tmp_path, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)  # fmt: skip
    start = time.monotonic()
    while not handlers_installed(proc.pid):
        time.sleep(0.0005)
    took = time.monotonic() - start
    mapped = Path(f"/proc/{proc.pid}/maps").read_text()  # the shared libraries loaded so far
    proc.kill()
    proc.wait()
    assert took < 1.0  # about 20 ms on a quiet machine: before any import but builtins
    assert "numpy" not in mapped  # NumPy (what the CLI imports first) is not loaded yet


def test_the_entry_point_imports_nothing_heavy_before_its_handlers() -> None:
    """``import scanvib_launch`` loads no numba, NumPy or scanvib room: the handlers come first."""
    probe = (
        "import sys; import scanvib_launch; "
        "print(sorted({m.split('.')[0] for m in sys.modules} & {'numba', 'numpy', 'scipy', "
        "'llvmlite', 'matplotlib'}), sorted(m for m in sys.modules if m.startswith('scanvib.')))"
    )
    out = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True
    ).stdout.split("] [")
    assert out[0] == "[" and out[1].strip() == "]", out


def test_an_interrupt_lost_in_a_callback_is_raised_again_quietly(tmp_path: Path) -> None:
    """A Ctrl-C that lands where Python can only print it ("Exception ignored", a __del__
    or a callback from C, as in numba's compiler) is kept quiet and raised again."""
    script = textwrap.dedent(
        """
        import os, signal, sys, time
        import scanvib_launch as launch
        launch.install()
        launch.running()

        class Victim:
            def __del__(self):
                os.kill(os.getpid(), signal.SIGINT)
                for _ in range(10_000):  # the handler runs here, inside __del__
                    pass

        try:
            Victim()
            time.sleep(5)
            print("not interrupted")
        except KeyboardInterrupt:
            print("raised again", launch.lost_interrupt())
        """
    )
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=60
    )
    assert done.stdout.strip() == "raised again True", done
    assert "Exception ignored" not in done.stderr and "Traceback" not in done.stderr, done


# --- the phases, in-process (no handler installed) -----------------------------------------


@pytest.fixture
def phases(monkeypatch: pytest.MonkeyPatch) -> launch._State:
    """A fresh phase record in place of the process's own."""
    state = launch._State()
    state.installed = True
    monkeypatch.setattr(launch, "_STATE", state)
    return state


def test_the_first_signal_raises_and_a_quick_second_is_ignored(phases: launch._State) -> None:
    launch.running()
    with pytest.raises(KeyboardInterrupt) as first:
        launch._handler(signal.SIGINT, None)
    assert not isinstance(first.value, launch.Terminated)
    assert launch._handler(signal.SIGINT, None) is None  # while the first takes effect
    phases.since -= launch.REPEAT_AFTER + 0.1  # ... unless it did not, a while later
    with pytest.raises(KeyboardInterrupt):
        launch._handler(signal.SIGINT, None)
    launch.cleaning_up()
    phases.since -= launch.REPEAT_AFTER + 0.1
    assert launch._handler(signal.SIGINT, None) is None  # never while the CLI cleans up
    assert launch.interrupt_status() == (130, "interrupted")


def test_sigterm_raises_terminated_with_status_143(phases: launch._State) -> None:
    launch.running()
    with pytest.raises(launch.Terminated):
        launch._handler(signal.SIGTERM, None)
    assert launch.interrupt_status() == (143, "terminated")


def test_phase_calls_do_nothing_when_no_handler_was_installed(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    state = launch._State()
    monkeypatch.setattr(launch, "_STATE", state)
    launch.running()
    launch.cleaning_up()
    assert state.phase == launch.STARTUP and not launch.lost_interrupt()
    assert launch.interrupt_status(launch.Terminated()) == (143, "terminated")


def test_a_failure_after_a_signal_is_reported_as_the_interrupt(
    phases: launch._State, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """numba's dispatcher can turn an interrupt into ``SystemError: ... returned a result
    with an exception set``: after a signal, that is the interrupt, not a bug (exit 70)."""
    from scanvib.cli import main, runs

    def interrupted_inside_c(args: object) -> int:
        phases.signum = signal.SIGTERM  # as the handler records it
        raise SystemError("CPUDispatcher(rk4_kernel) returned a result with an exception set")

    monkeypatch.setattr(runs, "cmd_config", interrupted_inside_c)
    assert main(["config"]) == 143
    assert capsys.readouterr().err == "scanvib: terminated; finished outputs were kept\n"

    def broken(args: object) -> int:
        raise SystemError("returned a result with an exception set")

    phases.signum = 0
    monkeypatch.setattr(runs, "cmd_config", broken)
    assert main(["config"]) == 70  # without a signal it is a bug
    assert capsys.readouterr().err.startswith("scanvib: internal error: SystemError")

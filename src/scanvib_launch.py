"""The ``scanvib`` console script's entry point: signals handled from the first instruction.

The console script runs :func:`main`. This module sits outside the package,
because ``import scanvib`` already imports numba and the identify room (a few
tenths of a second in which Ctrl-C would otherwise print a traceback), and it
imports only modules built into the interpreter (``_signal``, not ``signal``,
which imports ``enum``), so its handlers are in place a millisecond after the
script starts, before any other import. (A signal in the interpreter's own
start-up, before the script's first line, remains Python's.) SIGINT (Ctrl-C) and
SIGTERM (``kill``, a service manager) then act by phase:

start-up (imports, argument parsing)
    Nothing has been written: the process ends at once with one line,
    ``scanvib: interrupted during start-up; nothing was written`` (or
    ``terminated``), exit 130 (SIGINT) or 143 (SIGTERM).
the command
    The first signal raises :class:`KeyboardInterrupt` (:class:`Terminated`,
    a subclass, for SIGTERM) where the command is; the CLI keeps the outputs
    it finished, removes what it created, says so in one line and exits 130
    (143 for SIGTERM). A second signal in quick succession
    (:data:`REPEAT_AFTER`) is ignored while the first is on its way, and so
    is every signal while the CLI cleans up, so no traceback can start in
    the middle of that. An interrupt that lands in a callback from C (numba's
    compiler calls Python from llvmlite), where Python can only print it as
    "Exception ignored", is kept quiet and raised again a moment later
    (:func:`lost_interrupt`). A failure that follows a signal (an interrupt
    that a C extension turned into another error) is reported as the
    interrupt (:func:`signal_received`).
after the command (interpreter shutdown)
    The command's outcome is decided and printed: a signal ends the process
    at once with the command's own status (saying so in one line if the
    command was not interrupted before), and is ignored in the last steps of
    the interpreter's shutdown (Python itself would let one kill the process
    there, exit −2).

:func:`running`, :func:`cleaning_up`, :func:`signal_received` and
:func:`interrupt_status` are what the CLI calls; they do nothing harmful when
the handlers were never installed (``scanvib.cli.main`` called from Python or
from tests).

Examples
--------
>>> interrupt_status(KeyboardInterrupt())
(130, 'interrupted')
>>> interrupt_status(Terminated())
(143, 'terminated')
"""

from __future__ import annotations

# Builtin modules only (``signal`` would import ``enum``): the handlers come first.
import _signal as signal
import _thread
import atexit
import os
import sys
import time

TYPE_CHECKING = False  # typing.TYPE_CHECKING, without importing typing before the handlers
if TYPE_CHECKING:
    from collections.abc import Sequence
    from typing import Any

__all__ = [
    "REPEAT_AFTER",
    "Terminated",
    "cleaning_up",
    "install",
    "interrupt_status",
    "lost_interrupt",
    "main",
    "running",
    "signal_received",
]

#: A second signal this soon (s) after the first is ignored while the first takes effect.
REPEAT_AFTER = 1.0
#: The signals handled, and the exit status and word of each.
_STATUS = {signal.SIGINT: (130, "interrupted"), signal.SIGTERM: (143, "terminated")}
#: Phases of the process.
STARTUP, RUNNING, INTERRUPTED, CLEANUP, DONE = range(5)


class Terminated(KeyboardInterrupt):
    """The :class:`KeyboardInterrupt` of SIGTERM (exit status 143)."""


class _State:
    """The process's phase, the last signal and when it came (one instance: :data:`_STATE`)."""

    def __init__(self) -> None:
        self.installed = False
        self.phase = STARTUP
        self.signum = 0
        self.since = 0.0
        self.lost = False
        self.status = 0


_STATE = _State()


def _say(text: str) -> None:
    """Write one line to stderr without Python's buffers (safe in a signal handler)."""
    try:
        os.write(2, f"scanvib: {text}\n".encode("utf-8", "backslashreplace"))
    except OSError:  # stderr closed or full: nothing else can be told
        return


def _raise(signum: int) -> None:
    raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def _handler(signum: int, frame: Any) -> None:
    """The SIGINT and SIGTERM handler: acts by phase (see the module docstring)."""
    state = _STATE
    status, word = _STATUS.get(signum, (128 + signum, "interrupted"))
    if state.phase == STARTUP:
        _say(f"{word} during start-up; nothing was written")
        os._exit(status)
    if state.phase == DONE:  # the outcome is decided and printed; only the exit is left
        if not state.signum:
            _say(f"{word} while exiting; the command had finished")
        os._exit(state.status)
    if state.phase == CLEANUP:
        return
    if state.phase == INTERRUPTED and time.monotonic() - state.since < REPEAT_AFTER:
        return
    state.phase, state.signum, state.since = INTERRUPTED, signum, time.monotonic()
    _raise(signum)


def _redeliver() -> None:
    if _STATE.phase == RUNNING and _STATE.signum:
        _thread.interrupt_main(_STATE.signum)


def _unraisable(info: Any) -> None:
    """Keep an interrupt that Python could not raise (in a callback from C) quiet; raise it
    again in the main thread a moment later."""
    if _STATE.signum and isinstance(info.exc_value, KeyboardInterrupt):
        _STATE.lost = True
        if _STATE.phase == INTERRUPTED:
            import threading

            _STATE.phase = RUNNING
            timer = threading.Timer(0.01, _redeliver)
            timer.daemon = True
            timer.start()
        return
    sys.__unraisablehook__(info)


def install() -> None:
    """Install the handlers of SIGINT and SIGTERM (phase: start-up)."""
    _STATE.installed = True
    _STATE.phase = STARTUP
    for signum in _STATUS:
        signal.signal(signum, _handler)
    sys.unraisablehook = _unraisable


def running() -> None:
    """The command starts: the next signal raises :class:`KeyboardInterrupt` where it is."""
    if _STATE.installed:
        _STATE.phase = RUNNING


def cleaning_up() -> None:
    """The command ended (or failed); signals are ignored while the CLI cleans up."""
    if _STATE.installed and _STATE.phase != DONE:
        _STATE.phase = CLEANUP


def signal_received() -> int:
    """The signal (SIGINT, SIGTERM) the command received, 0 for none.

    An interrupt raised in a C extension can come back as another error (numba's
    dispatcher: ``SystemError: ... returned a result with an exception set``); a
    failure after a signal is that signal's consequence.
    """
    return _STATE.signum if _STATE.installed else 0


def lost_interrupt() -> bool:
    """Whether an interrupt was swallowed in a callback from C (a failure after it is its
    consequence, not a bug)."""
    return _STATE.lost


def interrupt_status(exc: BaseException | None = None) -> tuple[int, str]:
    """Exit status and word (``interrupted``, ``terminated``) of an interrupt.

    The signal received decides; without one (an interrupt raised by Python
    code), the exception's type does.
    """
    if _STATE.signum in _STATUS:
        return _STATUS[_STATE.signum]
    return _STATUS[signal.SIGTERM if isinstance(exc, Terminated) else signal.SIGINT]


def main(argv: Sequence[str] | None = None) -> int:
    """The console script: install the handlers, then import and run the CLI."""
    install()
    atexit.register(_ignore_signals)  # the first registered: the last to run
    from scanvib.cli import main as cli_main

    status = cli_main(argv)
    _STATE.status, _STATE.phase = status, DONE
    # An interrupt that landed in code run by ``exec`` of a string (dataclasses, numba's
    # generated code) marks itself "unhandled" in CPython, which would then end the
    # process by SIGINT (-2) instead of this status; each such ``exec`` clears the mark.
    exec("pass")
    return status


def _ignore_signals() -> None:
    """The last step of the exit (atexit): ignore the signals from here on.

    Late in its shutdown Python puts its handlers back to the default action,
    death by the signal (exit −2), but leaves ignored signals ignored. Until
    this runs (threads joined, other atexit callbacks), a signal still ends the
    process at once with the command's status (:func:`_handler`).
    """
    for signum in _STATUS:
        signal.signal(signum, signal.SIG_IGN)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

"""The ``scanvib`` command line: a thin layer over the library.

Every command takes the same parameter flags (see :func:`add_parameter_flags`)
and goes through the same three steps before any work starts: the
configuration is assembled and every setting the user made must take effect
(:func:`config_from_args`); the inputs and all outputs are resolved together
(:class:`scanvib.io.files.Outputs`), so no output can overwrite an input or
another output; sizes are checked against the machine (:mod:`scanvib.sim.budget`).

The command line is text: an argument that is not valid UTF-8 is refused, and
so is an empty path (:func:`scanvib.cli.parser.check_argv`, :data:`PATH_OPTIONS`).

Exit statuses. Every outcome ends with at most one line on stderr, control
characters escaped (:func:`scanvib.gateway.text.printable`), and never a traceback:

===  ====================================================================
0    done
2    bad input: a :class:`~scanvib.errors.ScanvibError` (``scanvib: error: ...``)
3    a run that failed (:class:`~scanvib.errors.SimulationError`)
70   an unexpected internal error, a bug (``SCANVIB_DEBUG=1`` shows the traceback)
74   a write the system refused midway: an output file
     (:class:`~scanvib.errors.WriteError`) or standard output (a full disk,
     ``> /dev/full``, a closed stdout)
130  interrupted (Ctrl-C, SIGINT); finished outputs are kept
141  the reader of stdout went away (``scanvib config | head``): quietly
143  terminated (SIGTERM); finished outputs are kept
===  ====================================================================

Files and folders a failed command created are removed again. A message that
cannot be written to stderr (``2> /dev/full``) is dropped; the exit status
still tells. Signals are handled from the console script's first instruction
(:mod:`scanvib_launch`).
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from collections.abc import Sequence
from typing import Any

import scanvib_launch as launch
from scanvib.cli.common import FLAG_KEYS, add_parameter_flags, config_from_args
from scanvib.cli.parser import PATH_OPTIONS, build_parser, check_argv
from scanvib.cli.runs import cmd_simulate
from scanvib.errors import ScanvibError, WriteError
from scanvib.gateway.text import printable
from scanvib.io import files

__all__ = ["EXIT_INTERNAL", "EXIT_IO", "EXIT_PIPE", "FLAG_KEYS", "PATH_OPTIONS",
           "add_parameter_flags", "build_parser", "config_from_args", "main"]  # fmt: skip

#: Exit status of an unexpected internal error (sysexits EX_SOFTWARE).
EXIT_INTERNAL = 70
#: Exit status of a write the system refused midway, stdout included (sysexits EX_IOERR).
EXIT_IO = WriteError.exit_status
#: Exit status after the reader of stdout went away (128 + SIGPIPE).
EXIT_PIPE = 141
_cmd_simulate = cmd_simulate  # the name tests used before the CLI became a package


class _StdoutError(Exception):
    """Standard output refused a write (not an OSError, so no handler on the way takes it)."""

    def __init__(self, error: OSError) -> None:
        super().__init__(error)
        self.error = error


class _Stdout:
    """Standard output for one command: a write the system refuses is :class:`_StdoutError`.

    A closed pipe stays :class:`BrokenPipeError` (exit 141); a closed stdout
    (``>&-``, ``sys.stdout`` None) is a failed write too.
    """

    def __init__(self, stream: Any) -> None:
        self.stream = stream

    def _guard(self, method: str, *args: Any) -> Any:
        if self.stream is None:
            raise _StdoutError(OSError(9, os.strerror(9)))  # EBADF
        try:
            return getattr(self.stream, method)(*args)
        except BrokenPipeError:
            raise
        except OSError as exc:
            raise _StdoutError(exc) from None

    def write(self, text: str) -> int:
        return int(self._guard("write", text) or 0)

    def writelines(self, lines: Any) -> None:
        self._guard("writelines", lines)

    def flush(self) -> None:
        if self.stream is not None:
            self._guard("flush")

    def __getattr__(self, name: str) -> Any:
        return getattr(self.stream, name)


class _Stderr:
    """Standard error for one command: a message it cannot take is dropped, not an error.

    After the first refused write, file descriptor 2 is pointed at
    ``/dev/null``, so the interpreter's last flush cannot fail either.
    """

    def __init__(self, stream: Any) -> None:
        self.stream = stream

    def write(self, text: str) -> int:
        if self.stream is not None:
            try:
                self.stream.write(text)
                if text.endswith("\n"):
                    self.stream.flush()
            except (OSError, ValueError):
                _to_devnull(self.stream)
                self.stream = None
        return len(text)

    def flush(self) -> None:
        if self.stream is not None:
            try:
                self.stream.flush()
            except (OSError, ValueError):
                _to_devnull(self.stream)
                self.stream = None

    def __getattr__(self, name: str) -> Any:
        return getattr(self.stream, name)


def _to_devnull(stream: Any) -> None:
    """Point ``stream``'s file descriptor at ``/dev/null`` (its unwritten bytes go there)."""
    try:
        fd = stream.fileno()
    except (AttributeError, OSError, ValueError):  # not a real file (a test's capture)
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, fd)
    finally:
        os.close(devnull)


def _say(text: str, status: int) -> int:
    """Print ``scanvib: TEXT`` (control characters escaped) on stderr; return ``status``."""
    sys.stderr.write(f"scanvib: {printable(text)}\n")
    return status


def _run(args: argparse.Namespace) -> int:
    """Run a command's handler with scanvib's own warning policy."""
    with warnings.catch_warnings():
        # Library warnings (NumPy, SciPy, matplotlib) are not for the user: scanvib says
        # what matters through its own `scanvib: warning:` lines.
        warnings.simplefilter("ignore")
        import numpy as np

        with np.errstate(all="ignore"):
            return int(args.handler(args))


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the command line (the console script calls it through
    :func:`scanvib_launch.main`)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    streams = sys.stdout, sys.stderr
    out = _Stdout(streams[0])
    sys.stdout, sys.stderr = out, _Stderr(streams[1])
    try:
        return _main(argv, out)
    finally:
        sys.stdout, sys.stderr = streams


def _muted(out: _Stdout) -> None:
    """Stop writing to stdout: its unwritten bytes go to ``/dev/null``, now and at exit."""
    if out.stream is not None:
        _to_devnull(out.stream)
        out.stream = None


def _main(argv: list[str], out: _Stdout) -> int:
    files.reset()
    try:
        check_argv(argv)
        args = build_parser().parse_args(argv)
        launch.running()
        try:
            status = _run(args)
            out.flush()  # a full disk or a closed pipe shows here, not at exit
        finally:
            launch.cleaning_up()
        return status
    except SystemExit:  # argparse: --help, --version, or a usage error (its one line is out)
        try:
            out.flush()
        except _StdoutError as exc:
            return _stdout_failed(exc, out)
        except BrokenPipeError:
            _muted(out)
            return EXIT_PIPE
        raise
    except _StdoutError as exc:
        files.remove_created_dirs()
        return _stdout_failed(exc, out)
    except ScanvibError as exc:
        files.remove_created_dirs()
        return _say(f"error: {exc}", exc.exit_status)
    except KeyboardInterrupt as exc:
        files.remove_created_dirs()  # keeps the finished files of an interrupted command
        status, word = launch.interrupt_status(exc)
        return _say(f"{word}; finished outputs were kept", status)
    except BrokenPipeError:
        # The reader went away (`scanvib config | head`): stop quietly, like other tools.
        _muted(out)
        return EXIT_PIPE
    except MemoryError:
        files.remove_created_dirs()
        return _say(
            "error: out of memory; allowed: a smaller job (every size is checked before a "
            "run, so this is a bug: please report it)",
            2,
        )
    except Exception as exc:  # a bug: one line, not a traceback, unless asked for
        files.remove_created_dirs()
        if launch.signal_received() or launch.lost_interrupt():  # the interrupt's consequence
            status, word = launch.interrupt_status()
            return _say(f"{word}; finished outputs were kept", status)
        if os.environ.get("SCANVIB_DEBUG"):
            raise
        return _say(
            f"internal error: {type(exc).__name__}: {exc} (a bug in scanvib; "
            "SCANVIB_DEBUG=1 shows the traceback)",
            EXIT_INTERNAL,
        )
    finally:
        files.reset()


def _stdout_failed(exc: _StdoutError, out: _Stdout) -> int:
    _muted(out)
    reason = exc.error.strerror or type(exc.error).__name__
    return _say(f"error: cannot write to standard output: {reason}", EXIT_IO)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

"""The ``scanvib`` command line: a thin layer over the library.

Every command takes the same parameter flags (see :func:`add_parameter_flags`)
and goes through the same three steps before any work starts: the
configuration is assembled and every setting the user made must take effect
(:func:`config_from_args`); the inputs and all outputs are resolved together
(:class:`scanvib.io.files.Outputs`), so no output can overwrite an input or
another output; sizes are checked against the machine (:mod:`scanvib.sim.budget`).

Any :class:`~scanvib.errors.ScanvibError` becomes one line on stderr and exit
status 2 (bad input) or 3 (a run that failed); there is never a traceback.
Folders a failed command created are removed again if they stayed empty. An
unexpected internal error is reported in one line with exit status 70
(``SCANVIB_DEBUG=1`` shows the traceback). Output into a closed pipe
(``scanvib config | head``) ends quietly with status 141, as for other tools.
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from collections.abc import Sequence

from scanvib.cli.common import FLAG_KEYS, add_parameter_flags, config_from_args
from scanvib.cli.parser import build_parser
from scanvib.cli.runs import cmd_simulate
from scanvib.errors import ScanvibError
from scanvib.io import files

__all__ = ["EXIT_INTERNAL", "EXIT_PIPE", "FLAG_KEYS", "add_parameter_flags", "build_parser",
           "config_from_args", "main"]  # fmt: skip

#: Exit status of an unexpected internal error (sysexits EX_SOFTWARE).
EXIT_INTERNAL = 70
#: Exit status after the reader of stdout went away (128 + SIGPIPE).
EXIT_PIPE = 141
_cmd_simulate = cmd_simulate  # the name tests used before the CLI became a package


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
    """Entry point of the ``scanvib`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    files.reset()
    try:
        status = _run(args)
        sys.stdout.flush()  # a closed pipe shows here, not at interpreter exit
        return status
    except ScanvibError as exc:
        files.remove_created_dirs()
        print(f"scanvib: error: {exc}", file=sys.stderr)
        return exc.exit_status
    except KeyboardInterrupt:
        files.remove_created_dirs()
        print("scanvib: interrupted; finished outputs were kept", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader went away (`scanvib config | head`): stop quietly, like other tools.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_PIPE
    except MemoryError:
        files.remove_created_dirs()
        print(
            "scanvib: error: out of memory; allowed: a smaller job (every size is checked "
            "before a run, so this is a bug: please report it)",
            file=sys.stderr,
        )
        return 2
    except Exception as exc:  # a bug: one line, not a traceback, unless asked for
        files.remove_created_dirs()
        if os.environ.get("SCANVIB_DEBUG"):
            raise
        print(
            f"scanvib: internal error: {type(exc).__name__}: {exc} (a bug in scanvib; "
            "SCANVIB_DEBUG=1 shows the traceback)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL
    finally:
        files.reset()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

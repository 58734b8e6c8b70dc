"""Temporary files of killed writers: named by their process, removed by the next write.

:func:`scanvib.io.files.atomic_open` writes ``NAME`` through a temporary file
``.NAME.<pid>.<8 random characters>.tmp`` beside it (:func:`temp_prefix`). A
writer killed with SIGKILL leaves that file behind; the next write of
``NAME`` into the same folder removes every such file whose process no longer
exists (:func:`remove_stale`). A file of a live process (another writer at
work, or any process of another user) and any other name are left alone.

Examples
--------
>>> import os
>>> temp_prefix("out/run.csv") == f".run.csv.{os.getpid()}."
True
>>> TEMP_NAME.fullmatch(".run.csv.12345.ab_cd123.tmp")["name"]
'run.csv'
"""

from __future__ import annotations

import contextlib
import os
import re
import stat
from pathlib import Path

__all__ = ["TEMP_EXTRA", "TEMP_NAME", "alive", "forget", "remove_stale", "temp_prefix"]

#: A temporary file of an atomic write: ``.NAME.<pid>.<8 random characters>.tmp``.
TEMP_NAME = re.compile(r"\.(?P<name>.+)\.(?P<pid>[0-9]{1,10})\.[a-z0-9_]{8}\.tmp")
#: Characters a temporary name adds to the output's: two dots, pid (7 digits), dot, 8, ".tmp".
TEMP_EXTRA = len(".") + len(".") + 7 + len(".") + 8 + len(".tmp")
#: Per folder, the temporary files of other processes found in it: output name → temp names.
_FOUND: dict[str, dict[str, list[str]]] = {}


def temp_prefix(path: str | Path) -> str:
    """The start of the temporary name of ``path`` written by this process."""
    return f".{Path(path).name}.{os.getpid()}."


def alive(pid: int) -> bool:
    """Whether process ``pid`` exists (one of another user counts as alive).

    Examples
    --------
    >>> alive(os.getpid())
    True
    """
    if pid <= 0:
        return True  # not a pid a writer has: never treat it as stale
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    return True


def forget() -> None:
    """Forget the folders listed so far (at the start of a command)."""
    _FOUND.clear()


def remove_stale(path: Path) -> None:
    """Remove the temporary files of ``path`` left by writers that are gone (killed).

    The folder is listed once per command (:func:`forget`), then each write
    looks only at the temporary files of its own name.
    """
    folder = os.path.realpath(path.parent if str(path.parent) else ".")
    temps = _FOUND.get(folder)
    if temps is None:
        temps = {}
        with contextlib.suppress(OSError), os.scandir(folder) as entries:
            for entry in entries:
                match = TEMP_NAME.fullmatch(entry.name)
                if match and int(match["pid"]) != os.getpid():
                    temps.setdefault(match["name"], []).append(entry.name)
        if len(_FOUND) > 1000:  # a long-lived process (the page server) never resets
            _FOUND.clear()
        _FOUND[folder] = temps
    for name in temps.pop(path.name, []):
        match = TEMP_NAME.fullmatch(name)
        if match is None or alive(int(match["pid"])):
            continue
        stale = os.path.join(folder, name)
        with contextlib.suppress(OSError):
            if stat.S_ISREG(os.lstat(stale).st_mode):
                os.unlink(stale)

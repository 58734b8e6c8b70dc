"""Where numba keeps scanvib's compiled kernels, without touching numba's settings for others.

numba's on-disk cache checks only the file that defines a kernel, not the
functions it calls from other modules, so an edit to ``model/plant.py``
would leave a stale compiled ``sim/simulate.py`` kernel in use. scanvib's
kernels are therefore cached in a folder named by a hash of the whole
package's source (every module, with its path relative to the package),
of the build switches that change compiled code (:data:`BUILD_SWITCHES`)
and of the numba version: any edit starts from a clean cache.

:func:`use_source_keyed_numba_cache` registers :class:`SourceKeyedLocator`
in front of numba's cache locators. It answers only for functions defined
in scanvib's own files and declines every other one, which numba then
places exactly as it would have (numba's global ``CACHE_DIR`` is left
alone). The folder is ``<base>/scanvib/numba-<version>-<hash>/<room>``, with
``<base>`` an explicit ``NUMBA_CACHE_DIR`` if there is one, else
``$XDG_CACHE_HOME`` or ``~/.cache``; ``<room>`` (``sim``, ``model``, …) keeps
modules of the same name in different rooms apart.

Every edit of the source makes a new folder, so the old ones are pruned when
a new one is started (:func:`prune_cache_folders`): a folder of another key
goes once nothing in it has changed for :data:`MAX_AGE_DAYS` days, except
the :data:`KEEP_NEWEST` most recent ones, which stay whatever their age (a
second checkout or an older version used now and then keeps its kernels).
Only folders named as :func:`cache_folder` names them are ever removed.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import sys
import time
from pathlib import Path
from types import FunctionType
from typing import Any

from numba.core import caching

from scanvib.version import __version__

__all__ = [
    "BUILD_SWITCHES",
    "KEEP_NEWEST",
    "MAX_AGE_DAYS",
    "PACKAGE_ROOT",
    "SourceKeyedLocator",
    "cache_folder",
    "prune_cache_folders",
    "source_digest",
    "use_source_keyed_numba_cache",
]

#: The package's source folder.
PACKAGE_ROOT = Path(__file__).resolve().parent
#: Environment variables that change what the kernels compile to (part of the key).
BUILD_SWITCHES = ("SCANVIB_NO_BORROW",)
#: A cache folder of another key is removed once unchanged for this many days...
MAX_AGE_DAYS = 7.0
#: ... unless it is one of this many most recently changed ones.
KEEP_NEWEST = 3
#: The names :func:`cache_folder` gives (numba version, scanvib version, 16 hex digits).
_FOLDER_NAME = re.compile(r"numba[^-/]+-[^-/]+-[0-9a-f]{16}")


def source_digest(root: Path = PACKAGE_ROOT) -> str:
    """16 hex digits of a SHA-256 over every module of the package and the build switches.

    Each module enters with its path relative to ``root``, so a file moved
    from one room to another changes the key too.

    Examples
    --------
    >>> len(source_digest())
    16
    """
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(b"\0")
        digest.update(path.read_bytes())
    for name in BUILD_SWITCHES:
        digest.update(f"{name}={os.environ.get(name, '')}".encode())
    return digest.hexdigest()[:16]


def cache_folder(digest: str | None = None) -> Path:
    """The folder of scanvib's kernels (see the module docstring).

    Examples
    --------
    >>> cache_folder("0123456789abcdef").name.endswith("-0123456789abcdef")
    True
    """
    import numba

    explicit = os.environ.get("NUMBA_CACHE_DIR")
    base = Path(explicit) if explicit else Path(
        os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    )  # fmt: skip
    key = source_digest() if digest is None else digest
    return base / "scanvib" / f"numba{numba.__version__}-{__version__}-{key}"


def _last_change(folder: Path) -> float:
    """The newest modification time (s since the epoch) of ``folder`` and everything in it."""
    newest = folder.lstat().st_mtime
    for root, dirs, files in os.walk(folder):
        for name in (*dirs, *files):
            try:
                newest = max(newest, os.lstat(os.path.join(root, name)).st_mtime)
            except OSError:  # removed meanwhile
                continue
    return newest


def prune_cache_folders(
    current: Path,
    now: float | None = None,
    max_age_days: float = MAX_AGE_DAYS,
    keep_newest: int = KEEP_NEWEST,
) -> list[Path]:
    """Remove the stale cache folders beside ``current`` (see the module docstring).

    Parameters
    ----------
    current : Path
        The folder in use (:func:`cache_folder`); never removed.
    now : float, optional
        The time to measure ages from, s since the epoch (default: now).
    max_age_days : float
        A folder unchanged for longer than this many days is stale.
    keep_newest : int
        The most recently changed folders of other keys kept whatever their age.

    Returns
    -------
    list of Path
        The folders removed. Errors (a folder removed meanwhile, no permission)
        are ignored: pruning never stops a run.

    Examples
    --------
    >>> import tempfile
    >>> root = Path(tempfile.mkdtemp())
    >>> old = root / "numba0.1-0.1-0123456789abcdef"
    >>> old.mkdir()
    >>> os.utime(old, (0.0, 0.0))  # last changed in 1970
    >>> prune_cache_folders(root / "numba0.1-0.1-fedcba9876543210", keep_newest=0) == [old]
    True
    >>> shutil.rmtree(root)
    """
    now = time.time() if now is None else now
    try:
        candidates = [
            p for p in current.parent.iterdir()
            if p != current and _FOLDER_NAME.fullmatch(p.name) and p.is_dir()
            and not p.is_symlink()
        ]  # fmt: skip
    except OSError:
        return []
    aged = []
    for path in candidates:
        try:
            aged.append((_last_change(path), path))
        except OSError:
            continue
    aged.sort(reverse=True)
    removed = []
    for changed, path in aged[max(keep_newest, 0) :]:
        if now - changed > max_age_days * 86400.0:
            shutil.rmtree(path, ignore_errors=True)
            if not path.exists():
                removed.append(path)
    return removed


def _cache_impl() -> Any:
    """numba's cache implementation class, which holds the list of locators."""
    public = getattr(caching, "CacheImpl", None)  # numba >= 0.61; before, _CacheImpl
    return public if public is not None else caching._CacheImpl


class SourceKeyedLocator(caching._CacheLocator):  # numba's locator base, in every version
    """Caches a kernel defined in scanvib's source in the folder :func:`cache_folder` names.

    Examples
    --------
    >>> SourceKeyedLocator.from_function(len, "/elsewhere/module.py") is None  # not scanvib's
    True
    """

    #: The folder, set by :func:`use_source_keyed_numba_cache` (None: not registered).
    folder: Path | None = None

    def __init__(self, py_func: FunctionType, py_file: str, folder: Path) -> None:
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        room = Path(py_file).resolve().parent.relative_to(PACKAGE_ROOT).as_posix()
        self._cache_path = str(folder / (room if room != "." else "_root"))

    def get_cache_path(self) -> str:
        """The room's subfolder of the source-keyed folder."""
        return self._cache_path

    def get_source_stamp(self) -> Any:
        """The file's modification time and size (the folder already names the source)."""
        st = os.stat(self._py_file)
        return st.st_mtime, st.st_size

    def get_disambiguator(self) -> str:
        """The first line of the function, as numba's own locators use."""
        return str(self._lineno)

    @classmethod
    def from_function(cls, py_func: FunctionType, py_file: str) -> SourceKeyedLocator | None:
        """A locator for a function in scanvib's source; None (numba decides) for any other."""
        if cls.folder is None or not _in_package(py_file):
            return None
        self = cls(py_func, py_file, cls.folder)
        try:
            self.ensure_cache_path()
        except OSError:
            return None  # not writable: numba falls back as it would have
        return self


def _in_package(py_file: str) -> bool:
    try:
        Path(py_file).resolve().relative_to(PACKAGE_ROOT)
    except (OSError, ValueError):
        return False
    return True


def use_source_keyed_numba_cache() -> Path:
    """Cache scanvib's kernels in the source-keyed folder; other numba users are unaffected.

    Idempotent. Returns the folder. Starting a new folder prunes the stale ones
    (:func:`prune_cache_folders`).

    Examples
    --------
    >>> folder = use_source_keyed_numba_cache()
    >>> folder == SourceKeyedLocator.folder
    True
    """
    folder = cache_folder()
    if getattr(sys, "frozen", False):  # pragma: no cover - a frozen executable has no source
        return folder
    if not folder.exists():  # a new key: the time to remove stale ones
        prune_cache_folders(folder)
    SourceKeyedLocator.folder = folder
    locators = _cache_impl()._locator_classes
    if SourceKeyedLocator not in locators:
        locators.insert(0, SourceKeyedLocator)
    return folder

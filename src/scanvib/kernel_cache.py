"""Where numba keeps scanvib's compiled kernels."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from scanvib.version import __version__

__all__ = ["use_source_keyed_numba_cache"]


def use_source_keyed_numba_cache() -> None:
    """Keep compiled kernels in a cache folder named by a hash of this package's source.

    numba's on-disk cache checks only the timestamp of the file that defines a
    kernel, not of the functions it calls from other modules, so an edit to
    ``plant.py`` would leave a stale compiled ``simulate.py`` kernel in use. A
    folder per source hash makes any edit start from a clean cache. An explicit
    ``NUMBA_CACHE_DIR`` is respected.
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    digest = hashlib.sha256()
    root = Path(__file__).parent
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(path.read_bytes())
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    from numba.core import config

    config.CACHE_DIR = str(base / "scanvib" / f"numba-{__version__}-{digest.hexdigest()[:16]}")

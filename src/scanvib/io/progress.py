"""Progress bars for long jobs: on a terminal only, never in CI or in a pipe.

Long library calls (a sweep, a tuning search, a study, an identification)
take ``progress: bool | None = None``; ``None`` shows a bar when standard
error is a terminal and the ``CI`` environment variable is unset, ``True``
and ``False`` force it on and off. The bar is :mod:`tqdm`'s and goes to
standard error, so standard output stays machine-readable.

Examples
--------
>>> from scanvib.io.progress import progress_bar, wants_progress
>>> wants_progress(False), wants_progress(True)
(False, True)
>>> with progress_bar(3, "runs", enabled=False) as bar:
...     for _ in range(3):
...         bar.update(1)
>>> bar.disable
True
"""

from __future__ import annotations

import os
import sys

from tqdm.auto import tqdm

__all__ = ["progress_bar", "wants_progress"]


def wants_progress(enabled: bool | None = None) -> bool:
    """Whether to draw a bar: ``enabled`` if given, else a terminal outside CI."""
    if enabled is not None:
        return bool(enabled)
    if os.environ.get("CI"):
        return False
    stream = sys.stderr
    return bool(getattr(stream, "isatty", None) and stream.isatty())


def progress_bar(total: int, desc: str, enabled: bool | None = None, unit: str = "run") -> tqdm:
    """A :class:`tqdm.tqdm` bar of ``total`` steps on standard error (disabled: counts only).

    Parameters
    ----------
    total : int
        Number of steps.
    desc : str
        What is counted, shown before the bar.
    enabled : bool or None
        See :func:`wants_progress`.
    unit : str
        Name of one step.
    """
    return tqdm(
        total=total,
        desc=desc,
        unit=unit,
        file=sys.stderr,
        disable=not wants_progress(enabled),
        leave=False,
        dynamic_ncols=True,
    )

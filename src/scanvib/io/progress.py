"""Progress bars for long jobs: on a terminal only, never in CI or in a pipe.

Long library calls (a sweep, a tuning search, a study, an identification)
take ``progress: bool | None = None``; ``None`` shows a bar when standard
error is a terminal and the ``CI`` environment variable is unset, ``True``
and ``False`` force it on and off. The bar is :mod:`tqdm`'s and goes to
standard error, so standard output stays machine-readable.

:func:`progress_bar` is the bar itself; :func:`steps` wraps it for a job of
named steps (the runs of a study): the bar shows the step being computed.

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

import contextlib
import os
import sys
from collections.abc import Callable, Iterator
from typing import IO, TYPE_CHECKING

if TYPE_CHECKING:  # tqdm is imported when a bar is made: a refusal need not wait for it
    from tqdm import tqdm

__all__ = ["ProgressOption", "Steps", "progress_bar", "steps", "wants_progress"]

#: What a long library call takes as ``progress``: ``None`` (a bar on a terminal),
#: ``True``/``False`` (forced), or a callable that receives each step's message
#: instead of a bar (the command line's former ``run NAME`` lines).
ProgressOption = bool | None | Callable[[str], None]


def wants_progress(enabled: bool | None = None, stream: IO[str] | None = None) -> bool:
    """Whether to draw a bar: ``enabled`` if given, else a terminal outside CI.

    Parameters
    ----------
    enabled : bool or None
        Forced on or off; ``None`` decides.
    stream : file, optional
        The stream the bar would go to (default: standard error).

    Examples
    --------
    >>> import io
    >>> from scanvib.io.progress import wants_progress
    >>> wants_progress(None, io.StringIO())  # not a terminal
    False
    """
    if enabled is not None:
        return bool(enabled)
    if os.environ.get("CI"):
        return False
    stream = sys.stderr if stream is None else stream
    return bool(getattr(stream, "isatty", None) and stream.isatty())


def progress_bar(
    total: int,
    desc: str,
    enabled: bool | None = None,
    unit: str = "run",
    *,
    initial: int = 0,
    file: IO[str] | None = None,
    leave: bool = False,
    bar_format: str | None = None,
) -> tqdm:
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
    initial : int
        Steps already done (a resumed job).
    file : file, optional
        Where the bar goes (default: standard error); with ``enabled=None`` a
        bar is drawn only if it is a terminal.
    leave : bool
        Keep the finished bar on its line (else it is erased).
    bar_format : str, optional
        tqdm's ``bar_format``.

    Examples
    --------
    Forced on into a string buffer (a terminal would show the same text):

    >>> import io
    >>> from scanvib.io.progress import progress_bar
    >>> buffer = io.StringIO()
    >>> with progress_bar(4, "runs", enabled=True, file=buffer, leave=True) as bar:
    ...     bar.update(4)
    >>> "4/4" in buffer.getvalue()
    True
    """
    from tqdm.auto import tqdm

    stream = sys.stderr if file is None else file
    return tqdm(
        total=total,
        desc=desc,
        unit=unit,
        initial=initial,
        file=stream,
        disable=not wants_progress(enabled, stream),
        leave=leave,
        dynamic_ncols=True,
        bar_format=bar_format,
    )


class Steps:
    """The named steps of a long job: a bar, or messages to a callable.

    Use :func:`steps` to make one. :meth:`begin` names the step about to run
    (the bar shows it; a callable receives it), :meth:`done` counts finished
    steps.

    Attributes
    ----------
    bar : tqdm.tqdm or None
        The bar (disabled when not drawn), None when a callable takes the messages.
    """

    def __init__(self, bar: tqdm | None, sink: Callable[[str], None] | None) -> None:
        self.bar, self._sink = bar, sink

    def begin(self, message: str) -> None:
        """The step about to run, e.g. a run's name."""
        if self._sink is not None:
            self._sink(message)
        elif self.bar is not None:
            self.bar.set_postfix_str(message, refresh=True)

    def done(self, n: int = 1) -> None:
        """``n`` more steps finished."""
        if self.bar is not None:
            self.bar.update(n)


@contextlib.contextmanager
def steps(
    total: int, desc: str, progress: ProgressOption = None, unit: str = "run"
) -> Iterator[Steps]:
    """A :class:`Steps` for ``total`` steps, closed (its bar erased) on exit.

    Parameters
    ----------
    total : int
        Number of steps.
    desc : str
        What the job is, shown before the bar.
    progress : bool, None or callable
        ``None``: a bar on a terminal outside CI; ``True``/``False``: forced;
        a callable: no bar, it receives the message of each :meth:`Steps.begin`.
    unit : str
        Name of one step.

    Examples
    --------
    >>> from scanvib.io.progress import steps
    >>> seen = []
    >>> with steps(2, "study", seen.append) as job:
    ...     for name in ("a", "b"):
    ...         job.begin(f"run {name}")
    ...         job.done()
    >>> seen
    ['run a', 'run b']
    """
    if callable(progress):
        yield Steps(None, progress)
        return
    bar = progress_bar(total, desc, progress, unit)
    try:
        yield Steps(bar, None)
    finally:
        bar.close()

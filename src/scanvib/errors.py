"""The one small error hierarchy of scanvib.

Every error that scanvib raises on purpose derives from :class:`ScanvibError`,
which is itself a :class:`ValueError`. The CLI turns any of them into a single
line on stderr and an exit status (2 for bad input, 3 for a run that failed).
"""

from __future__ import annotations

from typing import Any, Self

__all__ = [
    "DIVERGED",
    "OK",
    "REASON_NAMES",
    "RUNAWAY",
    "SAMPLED_UNSTABLE",
    "SAMPLE_RATE",
    "STEP",
    "UNSTABLE",
    "ConfigError",
    "OutputError",
    "ParameterError",
    "RunFailedError",
    "RunRefusedError",
    "ScanvibError",
    "SimulationError",
    "WriteError",
    "diverged",
]


def _rebuild(cls: type[ScanvibError], args: tuple[Any, ...], kwargs: dict[str, Any]) -> Any:
    """An error made again from its constructor's arguments (:meth:`ScanvibError.__reduce__`)."""
    return cls(*args, **kwargs)


class ScanvibError(ValueError):
    """Base class of every error scanvib raises on purpose.

    Its message is one line that names the field or argument at fault and
    what is allowed. ``exit_status`` is the command line's exit status for it.

    Every error pickles, so it crosses a process pool intact (the page's
    worker processes): the constructor's arguments are kept as it is made
    (:meth:`__new__`) and :meth:`__reduce__` makes the error again from them,
    then restores its attributes. A subclass with a constructor of its own
    needs nothing more.

    Examples
    --------
    >>> from scanvib.config.params import Config
    >>> try:
    ...     Config().with_values("controller", beta=-1.0)
    ... except ScanvibError as exc:
    ...     print(type(exc).__name__, exc.exit_status, str(exc).split(";")[0])
    ParameterError 2 controller.beta = -1.0 is out of range
    >>> import pickle
    >>> back = pickle.loads(pickle.dumps(RunFailedError("unstable", time=0.5, reason=UNSTABLE)))
    >>> type(back).__name__, str(back), back.time, back.reason
    ('RunFailedError', 'unstable', 0.5, 2)
    """

    exit_status: int = 2

    def __new__(cls, *args: Any, **kwargs: Any) -> Self:
        """Make the error and keep the constructor's arguments, for :meth:`__reduce__`."""
        made = super().__new__(cls, *args)
        made._made_with = (args, kwargs)
        return made

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickle as the constructor's call and the attributes set since (type, message kept)."""
        args, kwargs = self.__dict__.get("_made_with", (self.args, {}))
        state = {k: v for k, v in self.__dict__.items() if k != "_made_with"}
        return _rebuild, (type(self), args, kwargs), state


class ParameterError(ScanvibError):
    """A parameter is missing, of the wrong type, not finite or out of range.

    Examples
    --------
    >>> from scanvib.config.params import Config
    >>> Config().with_values("simulation", dt=0.0)
    Traceback (most recent call last):
    ...
    scanvib.errors.ParameterError: simulation.dt = 0.0 is out of range; ...
    """


class ConfigError(ScanvibError):
    """A configuration source (preset, TOML file, override) is unusable.

    Examples
    --------
    >>> from scanvib.config.sources import load_config
    >>> load_config(overrides={"controller.gamma": 1.0})
    Traceback (most recent call last):
    ...
    scanvib.errors.ConfigError: unknown key controller.gamma; allowed in [controller]: ...
    """


class OutputError(ScanvibError):
    """An output path cannot be written.

    Examples
    --------
    >>> import tempfile
    >>> from scanvib.io.files import check_file_target
    >>> check_file_target(tempfile.gettempdir())
    Traceback (most recent call last):
    ...
    scanvib.errors.OutputError: output file '...' is a folder
    """


#: Reason codes of a failed run (``scanvib.sim.batch.BatchResult.reason``); 0: the run finished.
OK, DIVERGED, UNSTABLE, RUNAWAY, STEP, SAMPLE_RATE, SAMPLED_UNSTABLE = range(7)
#: Short name of each reason code.
REASON_NAMES = ("", "diverged", "unstable", "runaway", "step", "sample_rate", "sampled_unstable")


class SimulationError(ScanvibError):
    """A simulation could not be completed (divergence, solver failure).

    Attributes
    ----------
    time : float or None
        For a divergence, the simulated time at which it was detected, in s.

    Examples
    --------
    >>> exc = diverged(1.25)
    >>> exc.exit_status, exc.time
    (3, 1.25)
    """

    exit_status = 3

    def __init__(self, message: str, time: float | None = None) -> None:
        super().__init__(message)
        self.time = time


def diverged(t: float) -> SimulationError:
    """The divergence error of a run that left its bound at time ``t`` (s).

    Examples
    --------
    >>> str(diverged(0.5)).split(" (")[0]
    'simulation diverged at t = 0.5 s'
    """
    return SimulationError(
        f"simulation diverged at t = {t:.6g} s (a state left the divergence bound or became NaN)",
        time=t,
    )


class RunFailedError(SimulationError):
    """A run that fails or would fail (exit 3); ``reason`` is a code of :data:`REASON_NAMES`.

    Examples
    --------
    >>> exc = RunFailedError("the loop is unstable", time=0.0, reason=UNSTABLE)
    >>> exc.exit_status, REASON_NAMES[exc.reason]
    (3, 'unstable')
    """

    def __init__(self, message: str, time: float, reason: int) -> None:
        super().__init__(message, time=time)
        self.reason = reason


class RunRefusedError(ParameterError):
    """A run refused for a setting that cannot work (exit 2); ``reason`` as for a failure.

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> from scanvib.sim.preflight import preflight
    >>> exc = preflight(PRESETS["paper"].with_values("controller", sample_rate=0.5))
    >>> type(exc).__name__, exc.exit_status, REASON_NAMES[exc.reason]
    ('RunRefusedError', 2, 'sample_rate')
    """

    def __init__(self, message: str, reason: int) -> None:
        super().__init__(message)
        self.reason = reason


class WriteError(OutputError):
    """Writing an output failed midway (a full disk, a quota, an I/O error): exit 74.

    The output path was fine when it was checked; the system refused the
    write itself. Nothing half-written is left: the temporary file is removed,
    and the command removes every file and folder it had created.

    Examples
    --------
    >>> exc = WriteError("cannot write 'o/fig5.png': No space left on device")
    >>> exc.exit_status, isinstance(exc, OutputError)
    (74, True)
    """

    #: sysexits EX_IOERR.
    exit_status = 74

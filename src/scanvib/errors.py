"""The one small error hierarchy of scanvib.

Every error that scanvib raises on purpose derives from :class:`ScanvibError`,
which is itself a :class:`ValueError`. The CLI turns any of them into a single
line on stderr and an exit status (2 for bad input, 3 for a run that failed).
"""

from __future__ import annotations


class ScanvibError(ValueError):
    """Base class of every error scanvib raises on purpose."""

    exit_status: int = 2


class ParameterError(ScanvibError):
    """A parameter is missing, of the wrong type, not finite or out of range."""


class ConfigError(ScanvibError):
    """A configuration source (preset, TOML file, override) is unusable."""


class OutputError(ScanvibError):
    """An output path cannot be written."""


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
    """

    exit_status = 3

    def __init__(self, message: str, time: float | None = None) -> None:
        super().__init__(message)
        self.time = time


def diverged(t: float) -> SimulationError:
    """The divergence error of a run that left its bound at time ``t`` (s)."""
    return SimulationError(
        f"simulation diverged at t = {t:.6g} s (a state left the divergence bound or became NaN)",
        time=t,
    )


class RunFailedError(SimulationError):
    """A run that fails or would fail (exit 3); ``reason`` is a code of :data:`REASON_NAMES`."""

    def __init__(self, message: str, time: float, reason: int) -> None:
        super().__init__(message, time=time)
        self.reason = reason


class RunRefusedError(ParameterError):
    """A run refused for a setting that cannot work (exit 2); ``reason`` as for a failure."""

    def __init__(self, message: str, reason: int) -> None:
        super().__init__(message)
        self.reason = reason

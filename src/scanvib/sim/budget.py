"""One size-and-cost check, run before any allocation or long computation.

Every size a user can type (a duration, a step, a sample rate, a number of
runs, lines or grid points, a file to read) turns into an estimate of the
memory and compute time it will take. :func:`check_cost` compares the
estimate with the limits of this machine and refuses, with one line that
names the field, its value, the estimate and the limit, before any work
starts.

Limits
------
memory
    Half of the machine's physical memory, or ``SCANVIB_MEMORY_LIMIT``
    (bytes) when that is set.
time
    24 hours of estimated compute, or ``SCANVIB_TIME_LIMIT`` (seconds).

The per-step costs below are deliberately pessimistic (about 3× what the
benchmarks measure on a 2-core machine), so a job that passes the check is
affordable, and one that fails it would not have finished in the limit.

Examples
--------
>>> from scanvib.sim.budget import check_cost, format_bytes
>>> format_bytes(3.2e9)
'3.2 GB'
>>> check_cost("simulation.duration = 3 s", nbytes=1e6, seconds=0.1, allowed="any")
"""

from __future__ import annotations

import math
import os
from typing import Any

from scanvib.errors import ParameterError

__all__ = [
    "FLOAT_BYTES",
    "SECONDS_PER_RK4_STEP",
    "SECONDS_PER_SAMPLED_STEP",
    "check_cost",
    "check_job",
    "check_run",
    "format_bytes",
    "format_seconds",
    "memory_limit",
    "run_cost",
    "time_limit",
]

#: Bytes of one float64 value.
FLOAT_BYTES = 8
#: Pessimistic wall time of one RK4 step of the continuous loop, s.
SECONDS_PER_RK4_STEP = 3e-7
#: Pessimistic wall time of one RK4 sub-step of the sampled (rig) loop, s (measured on the
#: 2-core machine with metrics streamed: about 0.2 µs quiet, 0.6 µs with it loaded by other
#: jobs, 3 s mems runs on a random plate).
SECONDS_PER_SAMPLED_STEP = 1e-6
_DEFAULT_TIME_LIMIT = 24 * 3600.0


def _env_number(name: str) -> float | None:
    text = os.environ.get(name)
    if text is None or not text.strip():
        return None
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise ParameterError(f"{name} = {text!r} is invalid; allowed: a number > 0")
    return value


def memory_limit() -> float:
    """The memory one job may plan to use, in bytes."""
    env = _env_number("SCANVIB_MEMORY_LIMIT")
    if env is not None:
        return env
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - non-POSIX
        total = 8e9
    return 0.5 * float(total)


def time_limit() -> float:
    """The estimated compute time one job may plan to take, in s."""
    env = _env_number("SCANVIB_TIME_LIMIT")
    return _DEFAULT_TIME_LIMIT if env is None else env


def format_bytes(n: float) -> str:
    """``3.2e9`` → ``'3.2 GB'`` (decimal units)."""
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n:.0f} B"


def format_seconds(s: float) -> str:
    """``7200`` → ``'2 h'``."""
    for unit, scale in (("days", 86400.0), ("h", 3600.0), ("min", 60.0)):
        if s >= scale:
            return f"{s / scale:.3g} {unit}"
    return f"{s:.3g} s"


def check_cost(what: str, *, nbytes: float = 0.0, seconds: float = 0.0, allowed: str) -> None:
    """Refuse a job whose estimated memory or time is over the limit.

    Parameters
    ----------
    what : str
        The field and value that drive the cost, e.g.
        ``"simulation.duration = 1e+09 s"``.
    nbytes : float
        Estimated peak memory, in bytes (inf or NaN count as over).
    seconds : float
        Estimated compute time, in s.
    allowed : str
        What would be accepted, for the message (e.g. ``"<= 4e5 s at this step"``).

    Raises
    ------
    ParameterError
        If either estimate is over its limit (exit status 2 on the CLI).
    """
    mem, wall = memory_limit(), time_limit()
    if not nbytes <= mem:
        raise ParameterError(
            f"{what} is too large: it needs about {format_bytes(nbytes)} of memory, over the "
            f"limit of {format_bytes(mem)} (half this machine's memory or SCANVIB_MEMORY_LIMIT); "
            f"allowed: {allowed}"
        )
    if not seconds <= wall:
        raise ParameterError(
            f"{what} is too large: it would take about {format_seconds(seconds)} of compute, over "
            f"the limit of {format_seconds(wall)} (SCANVIB_TIME_LIMIT); allowed: {allowed}"
        )


def _component_costs(config: Any, trajectory: bool = True) -> list[tuple[str, float, float, str]]:
    """(what, bytes, seconds, allowed) of each part of one run of ``config``.

    ``trajectory`` false: the run's rows are streamed into its metrics, not
    kept (a batch's metrics-only runs); its memory is then a few kB.
    """
    sim, ctrl, sens, scan = config.simulation, config.controller, config.sensors, config.scan
    row = 12 * FLOAT_BYTES  # one output row (scanvib.model.loop.COLUMNS)
    parts: list[tuple[str, float, float, str]] = []
    steps = sim.duration / sim.dt
    step_text = (
        f"simulation.duration = {sim.duration:g} s at simulation.dt = {sim.dt:g} s "
        f"({steps:.3g} steps)"
    )
    fix = "a shorter simulation.duration or a larger simulation.dt"
    if ctrl.sample_rate > 0:
        period = 1.0 / ctrl.sample_rate
        n = max(1.0, round(sim.duration * ctrl.sample_rate))
        n_sub = max(1.0, math.ceil(period / sim.dt - 1e-9))
        rows = n * n_sub + 1.0  # the hybrid kernel keeps every sub-step before save_every
        kept = rows / sim.save_every + 2.0
        if period < sim.dt:  # one sub-step per sample: the sample rate sets the step
            step_text = (
                f"simulation.duration = {sim.duration:g} s at controller.sample_rate = "
                f"{ctrl.sample_rate:g} Hz ({rows:.3g} steps, one per sample)"
            )
            fix = "a shorter simulation.duration or a lower controller.sample_rate"
        else:
            step_text = (
                f"simulation.duration = {sim.duration:g} s at simulation.dt = {sim.dt:g} s "
                f"({rows:.3g} steps)"
            )
        kept_bytes = kept * (row + 1) if trajectory else 0.0
        parts.append((step_text, kept_bytes, rows * SECONDS_PER_SAMPLED_STEP, fix))
        parts.append(
            (
                f"controller.sample_rate = {ctrl.sample_rate:g} Hz over simulation.duration = "
                f"{sim.duration:g} s ({n:.3g} samples)",
                n * 6 * FLOAT_BYTES if trajectory else 0.0,  # the per-sample record
                n * 1e-6,
                "a lower controller.sample_rate or a shorter simulation.duration",
            )
        )
        if sens.enabled:
            for name in ("drive_acc_rate", "head_acc_rate"):
                rate = getattr(sens, name) or ctrl.sample_rate
                readings = sim.duration * rate + sens.calibration_time * rate + 4.0
                parts.append(  # noise is drawn per reading (scanvib.rig.noise): time, no memory
                    (
                        f"sensors.{name} = {rate:g} Hz over simulation.duration = "
                        f"{sim.duration:g} s ({readings:.3g} readings)",
                        0.0,
                        readings * 5e-8,
                        f"a lower sensors.{name}",
                    )
                )
        if scan.pattern == "raster":
            # Only the segments that start within the run are built (scanvib.rig.scan).
            from scanvib.rig.scan import line_segments

            line = sum(d for d, _ in line_segments(config))
            within = sim.duration / line + 1.0 if line > 0 else 1.0
            segments = 4.0 * min(float(scan.lines), within)
            parts.append(
                (
                    f"scan.lines = {scan.lines}",
                    segments * 200.0,
                    segments * (1e-6 + n * 2e-9),
                    "fewer scan.lines",
                )
            )
    else:
        kept = steps / sim.save_every + 2.0
        factor = 3.0 if sim.solver == "reference" else 1.0
        seconds = steps * SECONDS_PER_RK4_STEP * (30.0 if sim.solver == "reference" else 1.0)
        kept_bytes = kept * row * factor if trajectory else 0.0
        parts.append((step_text, kept_bytes, seconds, fix + " (or a larger save_every)"))
    return parts


def check_job(config: Any) -> None:
    """Refuse a raster job (``scan.lines``) that could not be simulated in full.

    A run covers ``simulation.duration`` of its job, the start of a raster job
    of any length (the segments past the run are never built); a study of the
    job (``compare``, a suite scenario) runs all of it. One rule for both: the
    whole job, simulated at the run's step and sample rate with only its
    metrics kept, must fit the time limit of :func:`check_cost`. So
    ``scan.lines`` means the same everywhere, and a job no command could
    finish is refused before any work, naming the largest number of lines
    that could. A run of the start of such a job loses nothing: any
    ``scan.lines`` past the end of the run gives the same run.

    Raises
    ------
    ParameterError
        Naming ``scan.lines``, the job's length, the estimate, the limit and
        the largest ``scan.lines`` allowed.

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> raster = PRESETS["mems"].with_values("scan", pattern="raster", lines=5)
    >>> check_job(raster)
    >>> try:
    ...     check_job(raster.with_values("scan", lines=10**9))
    ... except ParameterError as exc:
    ...     print(str(exc).split(";")[0].split(":")[0], "|", str(exc).split("; ")[-1][:22])
    scan.lines = 1000000000 is too large | allowed: scan.lines <=
    """
    scan, sim = config.scan, config.simulation
    if scan.pattern != "raster":
        return
    from scanvib.rig.scan import line_segments

    line = sum(d for d, _ in line_segments(config))
    parts = [p for p in _component_costs(config, trajectory=False) if p[3] != "fewer scan.lines"]
    per_second = sum(p[2] for p in parts) / sim.duration  # compute s per simulated s
    job = float(scan.lines) * line
    seconds, wall = job * per_second, time_limit()
    if seconds <= wall:
        return
    most = math.floor(wall / (per_second * line)) if per_second * line > 0 else 0
    allowed = (
        f"scan.lines <= {most} at this step and sample rate"
        if most >= 1
        else "a shorter raster line (scan.line_length, scan.dwell) or a coarser step"
    )
    raise ParameterError(
        f"scan.lines = {scan.lines} is too large: the raster job lasts {format_seconds(job)} "
        f"of scan and simulating all of it would take about {format_seconds(seconds)} of "
        f"compute, over the limit of {format_seconds(wall)} (SCANVIB_TIME_LIMIT; a run may "
        f"cover the start of a job, but the job must be one scanvib could run); allowed: "
        f"{allowed}"
    )


def run_cost(config: Any, *, trajectory: bool = True) -> tuple[float, float]:
    """Estimated peak memory (bytes) and compute time (s) of one simulation.

    The run is the one :func:`~scanvib.sim.simulate.simulate` would make.

    Parameters
    ----------
    config : Config
        The run.
    trajectory : bool
        Its trajectory is kept, as :func:`~scanvib.sim.simulate.simulate` keeps
        it (default); false: only its metrics, as a batch computes them.
    """
    parts = _component_costs(config, trajectory)
    return sum(p[1] for p in parts), sum(p[2] for p in parts)


def check_run(
    config: Any, runs: int = 1, *, what: str | None = None, trajectory: bool = True
) -> None:
    """Refuse ``runs`` runs of ``config`` whose cost is over the limits (see :func:`check_cost`).

    A raster job that could not be run in full is refused first (:func:`check_job`).

    The largest cost component of one run is named (its field and value); for
    several runs, ``what`` names what multiplies them (e.g. the grid; default
    ``"N runs"``). ``trajectory`` false: the runs keep only their metrics
    (:func:`run_cost`).

    Examples
    --------
    >>> from scanvib.config.params import Config
    >>> from scanvib.sim.budget import check_run
    >>> check_run(Config())
    >>> c = Config().with_values("simulation", duration=1e9)
    >>> try:
    ...     check_run(c)
    ... except ValueError as e:
    ...     print(str(e)[:60])
    simulation.duration = 1e+09 s at simulation.dt = 0.0001 s (1
    """
    check_job(config)
    parts = _component_costs(config, trajectory)
    total_bytes = sum(p[1] for p in parts)
    total_seconds = sum(p[2] for p in parts)
    if runs > 1:
        # Batches keep one run's trajectory per worker, but every run's time.
        check_cost(what or f"{runs} runs", nbytes=total_bytes, seconds=total_seconds * runs,
                   allowed="fewer runs or shorter ones")  # fmt: skip
    worst = max(parts, key=lambda p: max(p[1] / memory_limit(), p[2] / time_limit()))
    check_cost(worst[0], nbytes=total_bytes, seconds=total_seconds, allowed=worst[3])

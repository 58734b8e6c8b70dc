"""Identify the plant of Eqs. (1)-(3) from rig logs: :func:`identify`.

Four stages, on all logs given together (they share one plant):

1. **Drive, Eq. (1)** (:func:`scanvib.identify.drive.fit_drive`). The encoder is the reference: the
   integral of Eq. (1), ẋ_t(t) - ẋ_t(t₀) = -(c_t/m_t)∫ẋ_t dt + (b_t/m_t)∫u dt,
   is linear in the two ratios, free of any accelerometer offset or scale
   error, and its error does not accumulate (it is the encoder's
   quantization at the two ends). Linear least squares over all samples, a
   free constant per log, the input delay (0-3 samples) picked by the
   smallest residual. Eq. (1) with an offset term is then fitted to the
   drive accelerometer, ẍ_meas = (1+s)(-(c_t/m_t)ẋ_t + (b_t/m_t)u) + o,
   which gives that accelerometer's offset o and scale error s; both are
   removed from it. The head accelerometer's offset is its mean at the
   standstill that starts the log (a test plan starts with one).
2. **Spring mode, spectrum** (:func:`scanvib.identify.spring.welch_peak`):
   the Welch PSD of the relative acceleration, its peak and half-power width.
3. **Spring mode and dead zone, ring-downs** (:mod:`scanvib.identify.spring`):
   k_s/m_s from the free response on the lobes where the head surely
   slides, c_s/m_s from the decay of the lobes of each ring-down at rest, d
   from the time the head coasts through the band between lobes.
4. **Refinement** (:mod:`scanvib.identify.fit`): all five ratios and the
   head accelerometer's gain by fitting the simulated relative acceleration
   to the measured one (multiple shooting, ``scipy.optimize.least_squares``),
   starting from stages 1-3. The fitted plant is then also run over each
   whole log from rest through the open-loop design
   (:func:`scanvib.sim.openloop.play`, ideal sensors) for the report.

Intervals
---------
The final 95 % half-width of each ratio (:func:`calibrated_half_width`) is

    √((1.96·σ_fit)² + Δ²)

with σ_fit the fit's standard error (cluster-robust over the shooting
segments, :mod:`scanvib.identify.fit`) and Δ the disagreement between the
fit and the independent early estimate of the same ratio: stage 1 for
b_t/m_t and c_t/m_t, stage 3 for k_s/m_s, c_s/m_s and d. Both stages see
the same plant through different equations, so a Δ larger than their
statistical errors is a model error (the sensors' filtering, the
quantization, the simulator's or the rig's departures from Eqs. (1)-(3))
that the fit's own residual cannot reveal; it enters the interval rather
than being left out. On 60 seeded synthetic rigs with the ``mems`` sensors
and 20 s plans (``bench/identify_coverage.py --seed 2024``) these intervals
held the truth in 98-100 % of the draws for every ratio (40 other draws on
13 s plans: 95-100 %), where the plain residual covariance held it in 30 %
(b_t/m_t) and 20 % (c_t/m_t) of them; the median half-width is still 0.01 %
of b_t/m_t, 0.08 % of c_t/m_t, 0.3 % of k_s/m_s, 1.3 % of c_s/m_s and 2.5 %
of d. The head accelerometer's gain γ has no early estimate: its interval
(:mod:`scanvib.identify.fit`) takes Student's t at the Satterthwaite degrees
of freedom of its variance and adds the stage-1 drive scale's error; it held
the truth in 57 of those 60 draws (51 with 1.96·σ_fit) and 40 of the 40
others, median half-width 0.5 % and 0.7 %.

Refused: an estimate that is not finite, not in the range of
:class:`scanvib.config.params.PlantParams`, or not distinguishable from 0 where the
model needs it positive (b_t/m_t, k_s/m_s) is an :class:`IdentifyError`, and
nothing is written.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from scanvib.config.params import Config
from scanvib.errors import ScanvibError
from scanvib.identify import spring
from scanvib.identify.base import Estimate, IdentifyError
from scanvib.identify.drive import DriveFit, fit_drive, shift, standstill
from scanvib.identify.fit import refine, starting_points
from scanvib.identify.logs import Log
from scanvib.io.progress import progress_bar

__all__ = ["Identification", "calibrated_half_width", "check_estimates", "identify"]


@dataclass(frozen=True)
class Identification:
    """Everything :func:`identify` found.

    Attributes
    ----------
    logs : list of Log
        The logs.
    drive : DriveFit
        Stage 1.
    spectrum : dict
        Stage 2 (:func:`scanvib.identify.spring.welch_peak`).
    ringdown : dict
        Stage 3: the ``ks_ms``, ``cs_ms`` and ``d`` estimates it could make.
    fit : scanvib.identify.fit.FitResult
        Stage 4.
    free_run : list of dict
        Per log: the fitted plant simulated over the whole log from rest
        (``model``: the relative acceleration as the sensors would read it,
        m/s²) and its ``nrmse``.
    config : Config
        The base configuration with the fitted plant.
    notes : list of str
        What a stage could not do, and other remarks.
    """

    logs: list[Log]
    drive: DriveFit
    spectrum: dict[str, Any]
    ringdown: dict[str, Any]
    fit: Any
    free_run: list[dict[str, Any]]
    config: Config
    notes: list[str]

    @property
    def estimates(self) -> dict[str, Estimate]:
        """The final estimate of each plant ratio."""
        return dict(self.fit.theta)

    def table(self) -> list[dict[str, Any]]:
        """One row per ratio: each stage's estimate and the final one with its interval."""
        early = {
            "drive (Eq. 1)": {"bt_mt": self.drive.bt_mt, "ct_mt": self.drive.ct_mt},
            "Welch PSD": {"ks_ms": self.spectrum["ks_ms"], "cs_ms": self.spectrum["cs_ms"]},
            "ring-down": self.ringdown,
        }
        rows = []
        for name, final in self.fit.theta.items():
            stages = {k: v[name].to_dict() for k, v in early.items() if name in v}
            rows.append({"parameter": name, "final": final.to_dict(), "stages": stages})
        return rows

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary (no arrays)."""
        f = self.fit
        spectrum = {
            k: v.to_dict() if isinstance(v, Estimate) else v
            for k, v in self.spectrum.items()
            if k not in ("f", "psd")
        }
        return {
            "logs": [{"file": g.source, "samples": g.n, "rate_hz": g.rate, "jitter": g.jitter}
                     for g in self.logs],
            "parameters": self.table(),
            "input_delay_samples": self.drive.delay,
            "calibration": [vars(c) for c in self.drive.calibrations],
            "drive_accelerometer_fit": self.drive.acc_fit,
            "head_gain": f.gain.to_dict(),
            "residual_offsets_m_s2": f.offsets,
            "spectrum": spectrum,
            "fit": {"rms_m_s2": f.rms, "r2": f.r2, "nrmse": f.nrmse, "noise_m_s2": f.sigma_rel,
                    "segments": f.segments, "iterations": f.iterations,
                    "simulations": f.evaluations, "message": f.message},
            "free_run_nrmse": [r["nrmse"] for r in self.free_run],
            "notes": self.notes,
        }  # fmt: skip


def _ideal(config: Config, log: Log) -> Config:
    """``config`` for simulating a log: its rate, ideal sensors, flat plate, no faults."""
    from scanvib.config.params import ControllerParams, FaultParams, SensorParams, SurfaceParams

    h = log.period
    sim = replace(config.simulation, dt=min(config.simulation.dt, h), duration=log.n * h,
                  window_start=0.0, save_every=1)  # fmt: skip
    return replace(
        config, controller=ControllerParams(sample_rate=log.rate), simulation=sim,
        sensors=SensorParams(), surface=SurfaceParams(), faults=FaultParams(),
    )  # fmt: skip


def free_run(config: Config, log: Log, fit: Any, index: int, delay: int) -> dict[str, Any]:
    """The fitted plant over the whole log from rest (open-loop design, ideal sensors)."""
    from scanvib.sim.openloop import play

    samples = play(_ideal(config, log), log.t - log.t[0], shift(log.u, delay)).samples
    n = min(log.n, samples.shape[0])
    model = np.zeros(log.n)
    model[:n] = fit.gain.value * samples[:n, 3] - samples[:n, 2] + fit.offsets[index]
    meas, mask = fit.measured[index], fit.masks[index]
    res = (meas - model)[mask]
    return {"model": model, "nrmse": float(np.sqrt(np.mean(res**2) / np.mean(meas[mask] ** 2)))}


def calibrated_half_width(final: Estimate, early: Estimate | None) -> float:
    """The reported 95 % half-width: √(final.half_width² + Δ²), Δ = final - early (module doc).

    Without an early estimate (its stage failed) Δ is 0.
    """
    delta = 0.0
    if early is not None and math.isfinite(early.value):
        delta = final.value - early.value
    return math.hypot(final.half_width, delta)


#: Plant ratios the model needs strictly positive (a zero one has no mode or no drive).
POSITIVE = ("bt_mt", "ks_ms")


def check_estimates(theta: dict[str, Estimate]) -> None:
    """Refuse estimates that are not finite, out of range or indistinguishable from 0.

    Raises
    ------
    IdentifyError
        Naming the ratio, its value and interval and what was expected.
    """
    from scanvib.config.params import PlantParams

    for name, est in theta.items():
        value, half = est.value, est.half_width
        if not (math.isfinite(value) and math.isfinite(half)):
            raise IdentifyError(
                f"the identified plant.{name} = {value:g} ± {half:g} is not finite; "
                "the logs do not determine it (check the columns and units of the logs)"
            )
        if name in POSITIVE and not value > half:
            raise IdentifyError(
                f"the identified plant.{name} = {value:.4g} ± {half:.2g} (95 %) is not "
                "distinguishable from 0; allowed: an interval above 0 (play a stronger test plan "
                "or check the units of u and the accelerometers)"
            )
    try:
        PlantParams(**{n: e.value for n, e in theta.items()})
    except ScanvibError as exc:
        raise IdentifyError(f"the identified plant is out of range: {exc}") from None


def identify(
    logs: list[Log], base: Config, max_nfev: int = 40, progress: bool | None = None
) -> Identification:
    """Identify the plant from ``logs`` (module docstring); ``base`` gives the other sections.

    Parameters
    ----------
    logs : list of Log
        The logs (:func:`scanvib.identify.logs.read_log`), one plant.
    base : Config
        The configuration whose plant is identified; its other sections are kept.
    max_nfev : int
        Largest number of residual evaluations of the refinement (stage 4).
    progress : bool or None
        A bar on standard error that names the stage and counts the
        refinement's evaluations (each simulates every log): ``None`` on a
        terminal outside CI, ``True``/``False`` forced.

    Returns
    -------
    Identification
        The estimates of every stage, the fit and the fitted configuration.

    Raises
    ------
    IdentifyError
        If the logs cannot determine the drive or the head mode, or an
        estimate is not finite or out of range (:func:`check_estimates`).
    LogError, ParameterError
        For logs at a rate or of a size the identification cannot take
        (:func:`check_logs`).

    Examples
    --------
    A log of a simulated rig at 200 Hz with ideal sensors playing a test plan
    (:func:`scanvib.identify.testplan.make_plan`); its plant comes back:

    >>> from scanvib.config.params import Config
    >>> from scanvib.identify.logs import log_from_samples
    >>> from scanvib.identify.pipeline import identify
    >>> from scanvib.identify.testplan import make_plan
    >>> from scanvib.sim.openloop import play
    >>> rig = Config().with_values("plant", ks_ms=900.0, cs_ms=2.0, d=0.5, bt_mt=0.7,
    ...                            ct_mt=0.9).with_values("controller", sample_rate=200.0)
    >>> plan = make_plan(rig, u_max=4.0, speed_max=0.1, duration=13.2)
    >>> log = log_from_samples(play(rig, plan.t, plan.u).samples)
    >>> found = identify([log], Config(), max_nfev=3)
    >>> {name: round(e.value, 2) for name, e in found.estimates.items()}
    {'bt_mt': 0.7, 'ct_mt': 0.9, 'ks_ms': 900.0, 'cs_ms': 2.0, 'd': 0.5}
    >>> found.config.plant.ks_ms == found.estimates["ks_ms"].value
    True
    """
    check_logs(logs)
    bar = progress_bar(max_nfev, "identify", progress, unit="evaluation")
    with bar, np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            return _identify(logs, base, max_nfev, bar)
        except (np.linalg.LinAlgError, FloatingPointError, ZeroDivisionError) as exc:
            raise IdentifyError(
                f"the logs are numerically degenerate for the identification ({exc}); check "
                "that they hold a test plan's response (scanvib testplan) in SI units"
            ) from None


#: Peak memory of the identification per log sample, bytes (Jacobian, segment arrays; ~4x).
BYTES_PER_SAMPLE = 2000.0
#: Compute time of the identification per log sample, s (about 3x the measured 4.5e-4 s).
SECONDS_PER_SAMPLE = 1.5e-3


def check_logs(logs: list[Log]) -> None:
    """Refuse logs the identification cannot use, before any work: rate and total size.

    Raises
    ------
    IdentifyError
        Without logs.
    LogError
        For a log with a value out of range (:func:`scanvib.identify.logs.check_values`) or
        sampled outside :data:`scanvib.identify.logs.MIN_RATE` ..
        :data:`scanvib.identify.logs.MAX_RATE`.
    ParameterError
        If the samples of all logs would take more memory or time than
        :func:`scanvib.sim.budget.check_cost` allows.
    """
    from scanvib.identify.logs import check_rate, check_values
    from scanvib.sim.budget import check_cost, memory_limit, time_limit

    if not logs:
        raise IdentifyError("no logs to identify from; allowed: one or more log files")
    for log in logs:
        check_values(log)
        check_rate(log.rate, f"log {log.source!r}")
    n = sum(log.n for log in logs)
    largest = min(memory_limit() / BYTES_PER_SAMPLE, time_limit() / SECONDS_PER_SAMPLE)
    check_cost(
        f"identify on {len(logs)} log(s) of {n} samples in all",
        nbytes=n * BYTES_PER_SAMPLE,
        seconds=n * SECONDS_PER_SAMPLE,
        allowed=f"at most {largest:.3g} samples in all on this machine (shorter or fewer logs)",
    )


def _identify(logs: list[Log], base: Config, max_nfev: int, bar: Any) -> Identification:
    notes: list[str] = []
    bar.set_postfix_str("stage 1: drive, Eq. (1)")
    drive = fit_drive(logs)
    cals = drive.calibrations
    stills = [standstill(log) for log in logs]
    if not all(s.any() for s in stills):
        notes.append("a log does not start at standstill: the head offset is only fitted")
    bar.set_postfix_str("stages 2-3: spring mode and dead zone")
    spectrum = spring.welch_peak(logs, cals)
    f_mode = spectrum["f_peak_hz"]
    ring: dict[str, Any] = {}
    for _ in range(2):  # the ring-down sharpens the mode that the lobe detection is tuned to
        ring = spring.fit_ringdown(logs, cals, f_mode)
        f_mode = math.sqrt(max(ring["ks_ms"].value, 1e-9)) / (2.0 * math.pi)
    if not 0.5 < f_mode < 0.25 * min(log.rate for log in logs):
        raise IdentifyError(
            f"the head mode at {f_mode:.4g} Hz is outside 0.5 Hz .. rate/4; "
            "log faster or check the accelerometer columns"
        )
    ks = ring["ks_ms"].value
    start = {"bt_mt": drive.bt_mt.value, "ct_mt": drive.ct_mt.value, "ks_ms": ks,
             "cs_ms": max(ring["cs_ms"].value, 0.02 * math.sqrt(ks))}  # fmt: skip
    stage3: dict[str, Any] = {"ks_ms": ring["ks_ms"]}
    try:
        for _ in range(2):
            found = spring.fit_lobes(logs, cals, start, f_mode)
            dec = spring.decrement_damping(found, logs, start)
            start["cs_ms"] = dec["cs_ms"].value
            dwell = spring.dwell_deadzone(found, logs, start)
            start["d"] = dwell["d"].value
        stage3.update(cs_ms=dec["cs_ms"], d=dwell["d"])
    except IdentifyError as exc:
        start.pop("d", None)
        notes.append(f"ring-down analysis incomplete ({exc}); the fit starts d from a grid")
    bar.total = len(starting_points(start, 0.0)) + max_nfev
    bar.set_postfix_str("stage 4: refinement")
    fit = refine(logs, cals, stills, start, f_mode, drive.delay, drive.rms, max_nfev=max_nfev,
                 on_evaluation=lambda: bar.update(1))  # fmt: skip
    clipped = sum(int((~m).sum()) for m in fit.masks)
    if clipped:
        notes.append(f"{clipped} samples at an accelerometer's full scale were left out of the "
                     "fit; lower the test plan's --acc-max or --u-max")  # fmt: skip
    early = {"bt_mt": drive.bt_mt, "ct_mt": drive.ct_mt, **stage3}
    theta = {n: replace(e, half_width=calibrated_half_width(e, early.get(n)))
             for n, e in fit.theta.items()}  # fmt: skip
    fit = replace(fit, theta=theta)
    check_estimates(theta)
    plant = replace(base.plant, linear=False, friction="deadzone",
                    **{n: e.value for n, e in theta.items()})  # fmt: skip
    config = replace(base, plant=plant)
    bar.set_postfix_str("free runs of the fitted plant")
    runs = [free_run(config, log, fit, i, drive.delay) for i, log in enumerate(logs)]
    return Identification(logs, drive, spectrum, stage3, fit, runs, config, notes)

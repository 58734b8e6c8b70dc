"""Every number and curve of the design page, computed only through scanvib's public API.

* :func:`live_analysis` (follows a slider; milliseconds): the closed-loop poles,
  the dominant pole and the margins as ``scanvib analyze`` computes them
  (:func:`scanvib.analysis.stability.closed_loop_poles`, ``dominant_pole``,
  ``stability_margins`` for Eq. (17) and passive; :func:`scanvib.analysis.rig_analysis.analyze_rig`
  for the rig controller), the sampled loop's poles in the z-plane
  (:func:`scanvib.discrete.sample_rate.sampled_loop_matrix`; its largest |z| is
  the spectral radius ``analyze`` prints) and the limit cycle's describing
  function (:func:`scanvib.analysis.limit_cycles.predict_limit_cycle`, ``df``);
* :func:`limit_cycle` (background): ``analyze``'s default ``orbit`` prediction;
* :func:`run_simulation` (background): the scenario run and the passive run beside
  it, as ``scanvib simulate`` runs them (:func:`scanvib.sim.simulate.simulate`,
  :func:`scanvib.sim.metrics.compute_metrics`; a ``compare`` method through
  :func:`scanvib.studies.compare.run_cell`), thinned for drawing, and the
  amplitude spectrum of x̃̈_s over the scan window.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from scanvib.analysis.limit_cycles import predict_limit_cycle
from scanvib.analysis.rig_analysis import analyze_rig
from scanvib.analysis.stability import closed_loop_poles, dominant_pole, stability_margins
from scanvib.discrete.sample_rate import plant_zoh, sampled_loop_matrix, spectral_radius
from scanvib.discrete.sampled import design_discrete
from scanvib.sim.metrics import compute_metrics
from scanvib.sim.simulate import SimulationResult, simulate
from scanvib.studies.compare import run_cell
from scanvib.ui.state import Composed

__all__ = [
    "METRIC_ROWS",
    "PLOT_POINTS",
    "SPECTRUM_MAX_HZ",
    "Analysis",
    "Run",
    "Trace",
    "limit_cycle",
    "live_analysis",
    "metrics_rows",
    "run_simulation",
    "spectrum",
    "thin",
]

#: The metrics table: (metric of :mod:`scanvib.sim.metrics`, label with unit).
METRIC_ROWS = (
    ("vib_rms", "vib_rms [m/s²]"),
    ("vib_rms_tail", "tail vib_rms [m/s²]"),
    ("speed_error_rms", "speed ripple, rms ẋ_t − v_td [m/s]"),
    ("limit_cycle", "limit cycle (1 = sustained)"),
    ("limit_cycle_freq", "limit cycle frequency [Hz]"),
    ("u_max", "u_max [input units]"),
)
#: Most points drawn per time curve.
PLOT_POINTS = 4000
#: Highest frequency of the spectrum view, Hz.
SPECTRUM_MAX_HZ = 50.0


@dataclasses.dataclass(frozen=True)
class Analysis:
    """The linear analysis views of one design (see :func:`live_analysis`).

    Attributes
    ----------
    kind : str
        The page's controller kind.
    s_poles : numpy.ndarray or None
        Continuous closed-loop poles, rad/s (None for a ``compare`` method).
    z_poles : numpy.ndarray or None
        Poles of the sampled linear loop (None when continuous).
    dominant : dict or None
        ``re``, ``im`` (rad/s), ``damping`` of the slowest pole, as ``analyze`` prints it.
    stable : bool
        The verdict (continuous poles, and the sampled loop when sampled).
    margins : dict or None
        ``gain_margin_db``, ``phase_margin_deg``, ``delay_margin_s``, crossovers (rad/s).
    spectral_radius : float or None
        Largest |z| of the sampled loop.
    limit_cycle : dict or None
        :meth:`~scanvib.analysis.limit_cycles.LimitCyclePrediction.to_dict` (Eq. 17 and passive).
    """

    kind: str
    s_poles: np.ndarray | None
    z_poles: np.ndarray | None
    dominant: dict[str, float] | None
    stable: bool
    margins: dict[str, Any] | None
    spectral_radius: float | None
    limit_cycle: dict[str, Any] | None


def limit_cycle(done: Composed, method: str = "orbit") -> dict[str, Any] | None:
    """``analyze``'s limit-cycle prediction of an Eq. (17) or passive design (else None).

    Examples
    --------
    >>> from scanvib.ui.state import Choice, compose, rig_from_preset
    >>> rig = rig_from_preset("mems")
    >>> limit_cycle(compose(rig, Choice.of(rig.config)), "df")["method"]
    'df'
    >>> limit_cycle(compose(rig, Choice.of(rig.config)._replace(kind="rig"))) is None
    True
    """
    if done.config.controller.kind == "rig" or not done.own:
        return None
    return predict_limit_cycle(done.config, method=method).to_dict()


def live_analysis(done: Composed, cycle: str | None = "df") -> Analysis:
    """The analysis views of ``done``; ``cycle``: the limit-cycle method (None: none).

    Examples
    --------
    >>> from scanvib.ui.state import Choice, compose, rig_from_preset
    >>> rig = rig_from_preset("mems")
    >>> a = live_analysis(compose(rig, Choice.of(rig.config)), cycle=None)
    >>> round(a.dominant["re"], 3), a.stable, a.spectral_radius < 1
    (-7.061, True, True)
    """
    config = done.config
    rate, delay = config.controller.sample_rate, config.controller.delay
    s_poles = dominant = margins = None
    stable = True
    if done.own and config.controller.kind == "rig":
        rig = analyze_rig(config)
        info = rig.to_dict()
        s_poles = np.array([p.value for p in rig.poles])
        dominant, margins, stable = info["dominant_pole"], rig.margins, rig.stable
    elif done.own:
        poles = closed_loop_poles(config)
        s_poles = np.array([p.value for p in poles])
        dominant = dominant_pole(poles).to_dict()
        stable = bool(max(p.value.real for p in poles) < 0.0)
        if config.controller.kind != "passive":
            margins = stability_margins(config).to_dict()
    z_poles = radius = None
    if rate > 0:
        design = done.cell.design if done.cell is not None else design_discrete(config)
        phi = plant_zoh(config, design.period)
        z_poles = np.linalg.eigvals(sampled_loop_matrix(config, design, delay, phi))
        radius = spectral_radius(config, design, delay, phi)
        stable = stable and radius < 1.0
    cycle_info = None if cycle is None else limit_cycle(done, cycle)
    return Analysis(done.choice.kind, s_poles, z_poles, dominant, stable, margins, radius,
                    cycle_info)  # fmt: skip


@dataclasses.dataclass(frozen=True)
class Trace:
    """One run, thinned for drawing: time (s), x̃̈_s (m/s²), ẋ_t and v_td (m/s), spectrum."""

    t: np.ndarray
    rel_acc: np.ndarray
    drive_vel: np.ndarray
    ref_vel: np.ndarray
    freq: np.ndarray
    amplitude: np.ndarray
    metrics: dict[str, float | None]


@dataclasses.dataclass(frozen=True)
class Run:
    """The scenario run of a design and the passive run beside it."""

    design: Trace
    passive: Trace


def thin(n: int, points: int = PLOT_POINTS) -> slice:
    """Every k-th of ``n`` samples, so at most ``points`` are drawn.

    Examples
    --------
    >>> thin(10_000, 4000)
    slice(None, None, 3)
    """
    return slice(None, None, max(1, math.ceil(n / points)))


def spectrum(t: np.ndarray, x: np.ndarray, start: float) -> tuple[np.ndarray, np.ndarray]:
    """One-sided amplitude spectrum of ``x`` from ``start`` on (Hann window, mean removed).

    Returns the frequencies (Hz, up to :data:`SPECTRUM_MAX_HZ`) and amplitudes (units of x):
    a sine of amplitude a on a bin reads a.

    Examples
    --------
    >>> t = np.arange(0.0, 10.0, 1e-3)
    >>> f, a = spectrum(t, 0.2 * np.sin(2 * np.pi * 8.0 * t), 0.0)
    >>> float(f[np.argmax(a)]), round(float(a.max()), 3)
    (8.0, 0.2)
    """
    keep = t >= start
    y = x[keep] - np.mean(x[keep])
    if y.size < 4:
        return np.zeros(0), np.zeros(0)
    window = np.hanning(y.size)
    amp = 2.0 * np.abs(np.fft.rfft(y * window)) / window.sum()
    freq = np.fft.rfftfreq(y.size, d=float(t[1] - t[0]))
    band = freq <= SPECTRUM_MAX_HZ
    return freq[band], amp[band]


def _trace(result: SimulationResult, metrics: dict[str, float | None]) -> Trace:
    t = result.t
    every = thin(t.size)
    freq, amp = spectrum(t, result["rel_acc"], result.config.simulation.window_start)
    fe = thin(freq.size)
    return Trace(t[every], result["rel_acc"][every], result["drive_vel"][every],
                 result["ref_vel"][every], freq[fe], amp[fe], metrics)  # fmt: skip


def run_simulation(done: Composed) -> Run:
    """Simulate ``done`` and its passive run (module docstring).

    Raises
    ------
    SimulationError
        If the design's run diverges (the message ``simulate`` prints).
    """
    if done.cell is not None:
        outcome = run_cell(done.cell)
        if outcome.result is None:
            from scanvib.errors import SimulationError

            raise SimulationError(outcome.status)
        design = _trace(outcome.result, compute_metrics(outcome.result))
    else:
        result = simulate(done.config)
        design = _trace(result, compute_metrics(result))
    passive = simulate(done.passive)
    return Run(design, _trace(passive, compute_metrics(passive)))


def metrics_rows(run: Run) -> list[tuple[str, float | None, float | None]]:
    """The metrics table: (label, design's value, passive's value), :data:`METRIC_ROWS` order.

    Examples
    --------
    >>> e = np.zeros(0)
    >>> run = Run(Trace(e, e, e, e, e, e, {"vib_rms": 0.01}), Trace(e, e, e, e, e, e, {}))
    >>> metrics_rows(run)[0]
    ('vib_rms [m/s²]', 0.01, None)
    """
    return [(label, run.design.metrics.get(key), run.passive.metrics.get(key))
            for key, label in METRIC_ROWS]  # fmt: skip

"""The sampled (discrete-time) controller's design: one design for every use.

The controller of Eqs. (9)-(12), (17) together with the reference filter of
Eq. (10) is linear in its state

    c = [q₁, q₂, u_c, v_td, v̇_td, b̂]

(b̂: the offset tracker, beyond the paper; the layout of every design,
:mod:`scanvib.discrete.layout`) and its inputs, the measurements
and the speed command,

    m = [ẋ_t, ẍ_t, ẍ_s, V_cmd]

(encoder velocity, drive accelerometer, head accelerometer; the relative
acceleration x̃̈_s = ẍ_s - ẍ_t is formed inside, as on the rig).

:func:`continuous_matrices` reads the matrices (A_c, B_c) of ċ = A_c c + B_c m
off the same scalar functions the continuous simulator integrates
(``controller.py``, ``reference.py``), by evaluating them at unit vectors, so
there is no second copy of the maths. :func:`design` discretises them with a
zero-order hold on the inputs over one sample period h = 1/f_s, exactly
(:func:`zoh`):

    c[k+1] = A_d c[k] + B_d m[k],   A_d = e^{A_c h},  B_d = ∫₀ʰ e^{A_c τ} dτ B_c

The reference filter is driven by a command held between samples, so its
part is exact. The motor input is u[k] = C_u c[k] (u_c plus the optional
feed-forward), then saturated and rate-limited.

The compiled step that runs a design (:func:`scanvib.discrete.controller.controller_step`,
used by the simulator, by log replay and to make the C export's test
vectors) and the :class:`~scanvib.discrete.controller.Controller` object are in
:mod:`scanvib.discrete.controller`; a design reaches them as one record
(:meth:`DiscreteDesign.record`).

The sample rate a design may run at is decided by one rule, in
:mod:`scanvib.discrete.sample_rate`.

Fault detection never fires on fault-free readings: the first sample after a
reset is the reference of the spike check, readings at an accelerometer's
clip level do not count as repeats, and the stuck-reading threshold is the
one that can work on the configured sensors (:func:`limits`,
:func:`scanvib.config.sensor_limits.stuck_threshold`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from numba import njit
from scipy.linalg import expm

from scanvib.config import sensor_limits
from scanvib.config.params import Config
from scanvib.discrete.layout import (
    CATD,
    CBIAS,
    CQ1,
    CQ2,
    CU,
    CVTD,
    M_ACC,
    M_CMD,
    M_HEAD,
    M_VEL,
    N_CTRL,
    N_MEAS,
)
from scanvib.discrete.rig_design import rig_matrices
from scanvib.errors import ParameterError
from scanvib.model.controller import control_rate, error_signals, estimator_rates, feedforward
from scanvib.model.reference import reference_jerk

__all__ = [
    "CATD",
    "CBIAS",
    "CQ1",
    "CQ2",
    "CU",
    "CVTD",
    "M_ACC",
    "M_CMD",
    "M_HEAD",
    "M_VEL",
    "N_CTRL",
    "N_MEAS",
    "DesignRecord",
    "DiscreteDesign",
    "continuous_matrices",
    "controller_rates",
    "design",
    "design_discrete",
    "fallback_row",
    "feedthrough_row",
    "limits",
    "output_row",
    "sample_period",
    "substeps",
    "zoh",
]


@njit(cache=True)
def controller_rates(
    c: np.ndarray, m: np.ndarray, alpha: float, beta: float, T: float, bt_mt: float,
    omega: float, xi: float, passive: bool, tau_b: float, out: np.ndarray,
) -> None:  # fmt: skip
    """ċ of the controller and reference (Eqs. 10, 11, 12, 17), into ``out``.

    With offset tracking (``tau_b > 0``) the state b̂ follows the measured
    relative acceleration with time constant τ_b and the estimator sees
    x̃̈_s - b̂ (beyond the paper; see :func:`design`).
    """
    measured = m[M_HEAD] - m[M_ACC]  # x̃̈_s: the difference of the accelerometers
    rel = measured - c[CBIAS]
    out[CBIAS] = (measured - c[CBIAS]) / tau_b if tau_b > 0.0 else 0.0
    dq1, dq2 = estimator_rates(c[CQ1], c[CQ2], rel, T)  # Eq. (11)
    err_vel, err_acc = error_signals(
        m[M_VEL], m[M_ACC], c[CQ1], c[CQ2], c[CVTD], c[CATD], alpha, T
    )  # Eqs. (9), (12)
    out[CQ1] = dq1
    out[CQ2] = dq2
    out[CU] = 0.0 if passive else control_rate(c[CU], err_vel, err_acc, beta, bt_mt)  # Eq. (17)
    out[CVTD] = c[CATD]
    out[CATD] = reference_jerk(c[CVTD], c[CATD], omega, xi, m[M_CMD])  # Eq. (10)


def _rates(config: Config, c: np.ndarray, m: np.ndarray) -> np.ndarray:
    ctrl, ref = config.controller, config.reference
    out = np.zeros(N_CTRL)
    controller_rates(
        c, m, ctrl.alpha, ctrl.beta, ctrl.T, config.plant.bt_mt, ref.omega, ref.xi,
        ctrl.kind == "passive", ctrl.offset_tracking, out,
    )  # fmt: skip
    return out


def continuous_matrices(config: Config) -> tuple[np.ndarray, np.ndarray]:
    """(A_c, B_c) of the controller and reference filter, ċ = A_c c + B_c m.

    The rates are linear in (c, m) with no constant term, so evaluating them
    at unit vectors gives the matrix columns exactly.
    """
    zero_c, zero_m = np.zeros(N_CTRL), np.zeros(N_MEAS)
    A = np.column_stack([_rates(config, e, zero_m) for e in np.eye(N_CTRL)])
    B = np.column_stack([_rates(config, zero_c, e) for e in np.eye(N_MEAS)])
    return A, B


def fallback_row(config: Config) -> np.ndarray:
    """Fu with u = Fu c: the velocity-matched feed-forward along the reference.

    For a passive controller the fallback is the constant input itself.
    """
    p = config.plant
    row = np.zeros(N_CTRL)
    if config.controller.kind == "passive":
        row[CU] = 1.0
        return row
    row[CVTD] = feedforward(1.0, 0.0, p.bt_mt, p.ct_mt)
    row[CATD] = feedforward(0.0, 1.0, p.bt_mt, p.ct_mt)
    return row


def feedthrough_row(config: Config) -> np.ndarray:
    """D_u with u = C_u c + D_u m: zero for Eq. (17).

    A passive run applies its input in proportion to the speed command, u =
    (u_passive/V_d)·V_cmd: the constant u_passive on the paper's speed step,
    and the same open-loop input scaled to each pass of a raster job.
    """
    row = np.zeros(N_MEAS)
    if config.controller.kind == "passive":
        row[M_CMD] = config.passive_input / config.reference.speed
    return row


def output_row(config: Config) -> np.ndarray:
    """C_u with u = C_u c: u_c plus the feed-forward when it is on (zero when passive)."""
    p, ctrl = config.plant, config.controller
    row = np.zeros(N_CTRL)
    if ctrl.kind == "passive":
        return row
    row[CU] = 1.0
    if ctrl.feedforward and ctrl.kind != "passive":
        # u_ff is linear in (v_td, v̇_td): read its coefficients off feedforward().
        row[CVTD] = feedforward(1.0, 0.0, p.bt_mt, p.ct_mt)
        row[CATD] = feedforward(0.0, 1.0, p.bt_mt, p.ct_mt)
    return row


class DesignRecord(NamedTuple):
    """A :class:`DiscreteDesign` as the compiled step takes it (:meth:`DiscreteDesign.record`).

    The fields are those of :class:`DiscreteDesign` (``h`` is its ``period``),
    with the arrays C-contiguous float64 and the flags and counts as bool and
    int, so that every design compiles to the same kernel.
    """

    Ad: np.ndarray
    Bd: np.ndarray
    Cu: np.ndarray
    Du: np.ndarray
    Fu: np.ndarray
    clip: np.ndarray
    h: float
    u_max: float
    rate_max: float
    spike: float
    initial_u: float
    stuck: int
    recover: int
    anti_windup: bool
    monitor: bool


@dataclass(frozen=True)
class DiscreteDesign:
    """A discretised controller: all that :func:`scanvib.discrete.controller.controller_step` needs.

    Attributes
    ----------
    Ad, Bd : numpy.ndarray
        Discrete state and input matrices, shapes (N_CTRL, N_CTRL) = (6, 6)
        and (N_CTRL, N_MEAS) = (6, 4).
    Cu, Du : numpy.ndarray
        Output rows, u = Cu · c + Du · m, shapes (N_CTRL,) and (N_MEAS,). Du is
        zero for the paper's controller (no feedthrough); baselines may use it.
    period : float
        Sample period h = 1/f_s, in s.
    u_max : float
        Saturation |u| ≤ u_max (``inf``: none), in input units.
    rate_max : float
        Rate limit |Δu| ≤ rate_max·h (``inf``: none), in input units per s.
    anti_windup : bool
        Clamp the controller state u_c so that the unsaturated output stays
        inside the limits (the state of Eq. 17 *is* its output, so this is
        exact back-calculation).
    initial_u : float
        u_c at reset (the passive input for a passive controller, else 0).
    Fu : numpy.ndarray
        Fallback output row, shape (N_CTRL,): u = Fu · c while a sensor fault lasts.
    spike : float
        Largest accepted jump of an accelerometer reading between samples, m/s².
    stuck : int
        Samples of an exactly repeated accelerometer reading that mean "stuck"
        (0: not checked); from a configuration, the threshold that takes
        effect on its sensors (:func:`scanvib.config.sensor_limits.stuck_threshold`).
    clip : numpy.ndarray
        Shape (2,): |reading| of the drive and head accelerometers at their
        range; a reading there is clipped, so its repeats are not "stuck"
        (:func:`scanvib.rig.sensors.clip_levels`; inf: no range).
    recover : int
        Healthy samples in a row that end the fallback.
    monitor : bool
        Check the readings for faults (off for a passive design, which reads none).

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> d = design_discrete(PRESETS["mems"])
    >>> d.Ad.shape, d.Bd.shape, d.period
    ((6, 6), (6, 4), 0.001)
    """

    Ad: np.ndarray
    Bd: np.ndarray
    Cu: np.ndarray
    period: float
    u_max: float = np.inf
    rate_max: float = np.inf
    anti_windup: bool = True
    initial_u: float = 0.0
    Fu: np.ndarray = field(default_factory=lambda: np.zeros(N_CTRL))
    Du: np.ndarray = field(default_factory=lambda: np.zeros(N_MEAS))
    spike: float = np.inf
    stuck: int = 0
    recover: int = 10
    monitor: bool = True
    clip: np.ndarray = field(default_factory=lambda: np.full(2, np.inf))

    def record(self) -> DesignRecord:
        """The design as the compiled step takes it (the arrays are not copied when
        they already are C-contiguous float64).

        Examples
        --------
        >>> from scanvib.config.params import PRESETS
        >>> rec = design_discrete(PRESETS["mems"]).record()
        >>> rec.h, rec.stuck, rec.monitor
        (0.001, 25, True)
        """

        def vector(x: np.ndarray) -> np.ndarray:
            return np.ascontiguousarray(x, dtype=np.float64)

        return DesignRecord(
            Ad=vector(self.Ad), Bd=vector(self.Bd), Cu=vector(self.Cu), Du=vector(self.Du),
            Fu=vector(self.Fu), clip=vector(self.clip), h=float(self.period),
            u_max=float(self.u_max), rate_max=float(self.rate_max), spike=float(self.spike),
            initial_u=float(self.initial_u), stuck=int(self.stuck), recover=int(self.recover),
            anti_windup=bool(self.anti_windup), monitor=bool(self.monitor),
        )  # fmt: skip


def zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation: A_d = e^{Ah}, B_d = ∫₀ʰ e^{Aτ} dτ B.

    Both come from one matrix exponential (:func:`scipy.linalg.expm`) of the
    block matrix [[A, B], [0, 0]]·h: the computation of
    :func:`scipy.signal.cont2discrete` with ``method="zoh"``, to the bit
    (``tests/discrete/test_sampled.py``), without importing
    :mod:`scipy.signal` (seconds of start-up).

    Parameters
    ----------
    A : numpy.ndarray
        State matrix, shape (n, n), 1/s.
    B : numpy.ndarray
        Input matrix, shape (n, m).
    h : float
        Sample period, s.

    Returns
    -------
    Ad, Bd : numpy.ndarray
        Shapes (n, n) and (n, m), C-contiguous.

    Examples
    --------
    A pure integrator x' = u held over h: x[k+1] = x[k] + h·u[k].

    >>> Ad, Bd = zoh(np.zeros((1, 1)), np.ones((1, 1)), 0.01)
    >>> float(Ad[0, 0]), float(Bd[0, 0])
    (1.0, 0.01)
    """
    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = A
    block[:n, n:] = B
    phi = expm(h * block)
    return np.ascontiguousarray(phi[:n, :n]), np.ascontiguousarray(phi[:n, n:])


def design(
    config: Config,
    sample_rate: float,
    *,
    u_max: float = np.inf,
    rate_max: float = np.inf,
    anti_windup: bool = True,
    spike: float = np.inf,
    stuck: int = 0,
    recover: int = 10,
    clip: np.ndarray | None = None,
) -> DiscreteDesign:
    """Discretise the controller of ``config`` at ``sample_rate`` (Hz), ZOH-exact.

    The paper's controller and the passive input come from
    :func:`continuous_matrices`, :func:`output_row` and :func:`feedthrough_row`;
    the rig controller (``controller.kind = 'rig'``) from
    :func:`scanvib.discrete.rig_design.rig_matrices`.
    """
    h = sample_period(sample_rate)
    if config.controller.kind == "rig":
        A, B, Cu, Du = rig_matrices(config)
    else:
        (A, B), Cu, Du = continuous_matrices(config), output_row(config), feedthrough_row(config)
    Ad, Bd = zoh(A, B, h)
    passive = config.controller.kind == "passive"
    return DiscreteDesign(
        Ad=Ad,
        Bd=Bd,
        Cu=Cu,
        period=h,
        u_max=u_max,
        rate_max=rate_max,
        anti_windup=anti_windup,
        initial_u=config.passive_input if passive else 0.0,
        Fu=fallback_row(config),
        spike=spike,
        stuck=stuck,
        recover=recover,
        Du=Du,
        monitor=not passive,
        clip=np.full(2, np.inf) if clip is None else np.asarray(clip, dtype=float),
    )


def sample_period(sample_rate: float) -> float:
    """h = 1/f_s, in s (ParameterError unless f_s is finite and > 0 Hz)."""
    if not (np.isfinite(sample_rate) and sample_rate > 0):
        raise ParameterError(
            f"controller.sample_rate = {sample_rate!r} is out of range; allowed: > 0 Hz"
        )
    return 1.0 / sample_rate


def substeps(period: float, dt: float) -> int:
    """RK4 sub-steps per controller sample so that each is at most ``dt``."""
    return max(1, math.ceil(period / dt - 1e-9))


def limits(config: Config) -> dict[str, Any]:
    """The actuator limits and fault checks of ``config``, as :func:`design` takes them.

    The stuck-reading threshold is the one that can take effect on the
    configured sensors (:func:`scanvib.config.sensor_limits.stuck_threshold`: off for
    ideal or noise-free readings, which repeat exactly without any fault), and
    readings at an accelerometer's clip level never count as repeats.
    """
    from scanvib.rig import sensors  # the sensor models import nothing of the controller

    c, act = config.controller, config.actuator
    return {
        "u_max": act.u_max,
        "rate_max": act.rate_max,
        "anti_windup": act.anti_windup,
        "spike": c.spike_threshold,
        "stuck": sensor_limits.stuck_threshold(config.sensors, c.sample_rate, c.stuck_samples),
        "recover": c.recover_samples,
        "clip": sensors.clip_levels(config.sensors),
    }


def design_discrete(config: Config) -> DiscreteDesign:
    """The discrete design that ``config`` describes (sample rate, limits, fault checks).

    Parameters
    ----------
    config : Config
        A configuration with ``controller.sample_rate`` > 0 (Hz).

    Returns
    -------
    DiscreteDesign
        :func:`design` at ``controller.sample_rate`` with the actuator limits
        and fault checks of :func:`limits`.

    Raises
    ------
    ParameterError
        If ``controller.sample_rate`` is not a finite rate > 0 Hz.

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> d = design_discrete(PRESETS["mems"])
    >>> d.period, d.spike, d.monitor
    (0.001, 10.0, True)
    """
    return design(config, config.controller.sample_rate, **limits(config))

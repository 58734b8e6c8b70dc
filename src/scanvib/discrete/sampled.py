"""The sampled (discrete-time) controller: one implementation for every use.

The controller of Eqs. (9)-(12), (17) together with the reference filter of
Eq. (10) is linear in its state

    c = [q₁, q₂, u_c, v_td, v̇_td]

and its inputs, the measurements and the speed command,

    m = [ẋ_t, ẍ_t, ẍ_s, V_cmd]

(encoder velocity, drive accelerometer, head accelerometer; the relative
acceleration x̃̈_s = ẍ_s - ẍ_t is formed inside, as on the rig).

:func:`continuous_matrices` reads the matrices (A_c, B_c) of ċ = A_c c + B_c m
off the same scalar functions the continuous simulator integrates
(``controller.py``, ``reference.py``), by evaluating them at unit vectors, so
there is no second copy of the maths. :func:`design` discretises them with a
zero-order hold on the inputs over one sample period h = 1/f_s, exactly:

    c[k+1] = A_d c[k] + B_d m[k],   A_d = e^{A_c h},  B_d = ∫₀ʰ e^{A_c τ} dτ B_c

(one matrix exponential of the block matrix [[A_c, B_c], [0, 0]]·h). The
reference filter is driven by a command held between samples, so its part is
exact. The motor input is u[k] = C_u c[k] (u_c plus the optional
feed-forward), then saturated and rate-limited.

:func:`controller_step` is the compiled step used by the simulator, by log
replay and to make the C export's test vectors; :class:`Controller` wraps it
in a small object with ``reset()`` and ``step()`` that allocates nothing per
step.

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
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import ArrayLike
from scipy.linalg import expm

from scanvib.config import sensor_limits
from scanvib.config.params import Config
from scanvib.errors import ParameterError
from scanvib.model.controller import control_rate, error_signals, estimator_rates, feedforward
from scanvib.model.reference import reference_jerk

N_CTRL = 6
CQ1, CQ2, CU, CVTD, CATD, CBIAS = range(N_CTRL)
N_MEAS = 4
M_VEL, M_ACC, M_HEAD, M_CMD = range(N_MEAS)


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


@dataclass(frozen=True)
class DiscreteDesign:
    """A discretised controller: everything :func:`controller_step` needs.

    Attributes
    ----------
    Ad, Bd : numpy.ndarray
        Discrete state and input matrices, shapes (5, 5) and (5, 4).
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
        Fallback output row: u = Fu · c while a sensor fault lasts.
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


def zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation: A_d = e^{Ah}, B_d = ∫₀ʰ e^{Aτ} dτ B.

    Both come from one matrix exponential of the block matrix [[A, B], [0, 0]]·h.
    """
    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = A
    block[:n, n:] = B
    phi = expm(block * h)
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
    """Discretise the controller of ``config`` at ``sample_rate`` (Hz), ZOH-exact."""
    h = sample_period(sample_rate)
    Ad, Bd = zoh(*continuous_matrices(config), h)
    passive = config.controller.kind == "passive"
    return DiscreteDesign(
        Ad=Ad,
        Bd=Bd,
        Cu=output_row(config),
        period=h,
        u_max=u_max,
        rate_max=rate_max,
        anti_windup=anti_windup,
        initial_u=config.passive_input if passive else 0.0,
        Fu=fallback_row(config),
        spike=spike,
        stuck=stuck,
        recover=recover,
        Du=feedthrough_row(config),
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


def design_from_config(config: Config) -> DiscreteDesign:
    """The discrete design that ``config`` describes (sample rate, limits, fault checks)."""
    return design(config, config.controller.sample_rate, **limits(config))


#: Health-monitor state of :func:`controller_step` (one float array).
H_GOOD = 0  # 0..2: last good [ẋ_t, ẍ_t, ẍ_s]
H_SAME = 3  # 3..4: how many samples ẍ_t, ẍ_s have repeated exactly
H_RAW = 5  # 5..6: previous raw ẍ_t, ẍ_s
H_OK = 7  # healthy samples in a row
H_FAULT = 8  # 1.0 while the fallback is active
H_BAD = 9  # bad samples in a row
H_CMD = 10  # last finite speed command
H_SEEN = 11  # 1.0 once a sample has been read (the first one is the reference)
N_HEALTH = 12


@njit(cache=True)
def _is_fault(
    m: np.ndarray, health: np.ndarray, spike: float, stuck: int, clip: np.ndarray, h: float
) -> bool:
    """Detect a faulty sample: NaN/inf (also a dropped sample), spike or stuck reading.

    A spike is an accelerometer reading more than ``spike`` (m/s²) from the
    last good one, or a velocity reading further from the last good one than
    an acceleration of ``spike`` could carry it since then. The first sample
    after a reset has nothing to jump from: its finite readings are the last
    good ones (a standing offset larger than ``spike`` is not a spike). A
    reading at its clip level (|x| ≥ ``clip``) is saturated, not stuck.
    """
    if health[H_SEEN] == 0.0:
        for i in range(3):
            if math.isfinite(m[i]):
                health[H_GOOD + i] = m[i]
        health[H_SEEN] = 1.0
    bad = not math.isfinite(m[M_CMD])
    for i in range(3):
        if not math.isfinite(m[i]):
            bad = True
    reach = spike * h * (health[H_BAD] + 1.0)
    if math.isfinite(m[M_VEL]) and abs(m[M_VEL] - health[H_GOOD + M_VEL]) > reach:
        bad = True
    for i in range(1, 3):  # the accelerometer channels
        x = m[i]
        if math.isfinite(x) and abs(x - health[H_GOOD + i]) > spike:
            bad = True
        if x == health[H_RAW + i - 1] and abs(x) < clip[i - 1]:
            health[H_SAME + i - 1] += 1.0
        else:
            health[H_SAME + i - 1] = 0.0
        health[H_RAW + i - 1] = x
        if stuck > 0 and health[H_SAME + i - 1] >= stuck:
            bad = True
    return bad


@njit(cache=True)
def controller_step(
    c: np.ndarray, m: np.ndarray, u_prev: float, Ad: np.ndarray, Bd: np.ndarray,
    Cu: np.ndarray, Du: np.ndarray, Fu: np.ndarray, h: float, u_max: float, rate_max: float,
    anti_windup: bool, spike: float, stuck: int, clip: np.ndarray, recover: int, monitor: bool,
    offsets: np.ndarray, health: np.ndarray, tmp: np.ndarray,
) -> float:  # fmt: skip
    """One controller sample: output u[k] from c[k], then c[k+1] in place.

    Parameters
    ----------
    c : numpy.ndarray
        Controller state c[k] (updated to c[k+1]).
    m : numpy.ndarray
        Raw readings m[k] = [ẋ_t, ẍ_t, ẍ_s, V_cmd] (encoder velocity, drive and
        head accelerometers, speed command), SI units; NaN marks a dropped
        sample. Not modified.
    u_prev : float
        The input applied over the previous sample (for the rate limit).
    Ad, Bd, Cu, Du, Fu, h, u_max, rate_max, anti_windup, spike, stuck, clip, recover, monitor
        The :class:`DiscreteDesign`.
    offsets : numpy.ndarray
        Accelerometer offsets [drive, head] to subtract (standstill calibration).
    health : numpy.ndarray
        Health-monitor state, length ``N_HEALTH`` (``H_FAULT`` is the flag).
    tmp : numpy.ndarray
        Work array of length N_CTRL + N_MEAS.

    Returns
    -------
    float
        u[k] = Cu·c[k] + Du·m[k] (offsets removed), saturated to ±u_max and
        rate-limited to ±rate_max·h; always finite.

    Notes
    -----
    Fault fallback: a sample that is NaN/inf, jumps more than ``spike`` from
    the last good accelerometer reading, or repeats exactly ``stuck`` times
    starts the fallback. While it lasts, the estimator states are frozen, the
    reference keeps running, and the output is u = Fu·c, the input that makes
    Eq. (1) follow the reference (velocity-matched feed-forward); u_c is set
    so that the output stays continuous when control resumes after
    ``recover`` healthy samples in a row. A non-finite speed command is a
    fault too, and the last finite command stands in for it. With ``monitor``
    off (a passive design, which reads no sensor) nothing is checked.
    """
    if monitor and _is_fault(m, health, spike, stuck, clip, h):
        health[H_OK] = 0.0
        health[H_BAD] += 1.0
        health[H_FAULT] = 1.0
    else:
        health[H_OK] += 1.0
        health[H_BAD] = 0.0
        for i in range(3):
            health[H_GOOD + i] = m[i]
        if health[H_FAULT] != 0.0 and health[H_OK] >= recover:
            health[H_FAULT] = 0.0
    faulted = health[H_FAULT] != 0.0
    # Offset-corrected readings; during a fault, the last good ones (never a bad one).
    mc = tmp[N_CTRL:]
    for j in range(3):
        mc[j] = health[H_GOOD + j] if faulted else m[j]
        if not (monitor or math.isfinite(mc[j])):
            mc[j] = 0.0  # unmonitored (passive): a bad reading must not reach the state
    mc[M_ACC] -= offsets[0]
    mc[M_HEAD] -= offsets[1]
    if math.isfinite(m[M_CMD]):  # a non-finite command holds the last finite one
        health[H_CMD] = m[M_CMD]
    mc[M_CMD] = health[H_CMD]
    u_law = 0.0  # the control law's output
    for i in range(N_CTRL):
        u_law += Cu[i] * c[i]
    for j in range(N_MEAS):
        u_law += Du[j] * mc[j]
    u_free = u_law
    if faulted:
        u_free = 0.0
        for i in range(N_CTRL):
            u_free += Fu[i] * c[i]
    u = min(max(u_free, -u_max), u_max)
    du = rate_max * h
    u = min(max(u, u_prev - du), u_prev + du)
    if faulted or (anti_windup and u != u_free):
        # Back-calculation: move u_c so that the control law's output equals u.
        c[CU] += u - u_law
    for i in range(N_CTRL):
        if faulted and i != CVTD and i != CATD:
            tmp[i] = c[i]  # hold the estimator and u_c; only the reference runs
            continue
        acc = 0.0
        for j in range(N_CTRL):
            acc += Ad[i, j] * c[j]
        for j in range(N_MEAS):
            if faulted and j != M_CMD:
                continue  # the reference only needs the command
            acc += Bd[i, j] * mc[j]
        tmp[i] = acc
    for i in range(N_CTRL):
        c[i] = tmp[i]
    return u


class Controller:
    """The sampled controller as a small object: ``reset()``, ``calibrate()``, ``step()``.

    Parameters
    ----------
    design : DiscreteDesign
        The discretised controller (see :func:`design`).

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> ctrl = Controller(design(PRESETS["paper"], sample_rate=1000.0))
    >>> ctrl.calibrate(drive_acc=[0.01, 0.03], head_acc=[-0.02, 0.0])
    >>> u = ctrl.step(drive_vel=0.0, drive_acc=0.0, head_acc=0.0, command=0.05)
    """

    def __init__(self, design: DiscreteDesign) -> None:
        self.design = design
        self.state = np.zeros(N_CTRL)
        self.offsets = np.zeros(2)
        self.health = np.zeros(N_HEALTH)
        self._m = np.zeros(N_MEAS)
        self._tmp = np.zeros(N_CTRL + N_MEAS)
        self.u = 0.0
        self.reset()

    def reset(self) -> None:
        """Zero the filters, the reference, the offset tracker and the fault monitor.

        u_c returns to its initial value; the calibrated offsets are kept.
        """
        self.state[:] = 0.0
        self.state[CU] = self.design.initial_u
        self.health[:] = 0.0
        self.u = self.design.initial_u

    def calibrate(self, drive_acc: ArrayLike, head_acc: ArrayLike) -> None:
        """Set the accelerometer offsets from readings taken at standstill, m/s².

        With the drive at rest both true accelerations are zero, so the mean
        reading of each accelerometer is its offset. Non-finite readings are
        ignored; with none left the offset stays as it was.
        """
        for i, readings in enumerate((drive_acc, head_acc)):
            values = np.asarray(readings, dtype=float)
            values = values[np.isfinite(values)]
            if values.size:
                self.offsets[i] = float(np.mean(values))

    @property
    def fault(self) -> bool:
        """True while the sensor-fault fallback is active."""
        return bool(self.health[H_FAULT])

    def step(self, drive_vel: float, drive_acc: float, head_acc: float, command: float) -> float:
        """Advance one sample with the raw readings (SI units; NaN = missing); return u[k]."""
        d, m = self.design, self._m
        m[M_VEL], m[M_ACC], m[M_HEAD], m[M_CMD] = drive_vel, drive_acc, head_acc, command
        self.u = controller_step(
            self.state, m, self.u, d.Ad, d.Bd, d.Cu, d.Du, d.Fu, d.period, d.u_max, d.rate_max,
            d.anti_windup, d.spike, d.stuck, d.clip, d.recover, d.monitor, self.offsets,
            self.health, self._tmp,
        )  # fmt: skip
        return self.u

"""The sampled controller at run time: the compiled step and the :class:`Controller` object.

:func:`controller_step` runs one sample of a design
(:class:`~scanvib.discrete.sampled.DiscreteDesign`, as its record
:class:`~scanvib.discrete.sampled.DesignRecord`) on the controller's
:class:`ControllerState`: the state vector c, the fault monitor's record
(:data:`HEALTH_DTYPE`), the accelerometer offsets and a work vector. It is
the one implementation used by the simulator
(:func:`scanvib.sim.rig_loop.hybrid_kernel`), by log replay and to make the C
export's test vectors; :class:`Controller` wraps it in a small object with
``reset()``, ``calibrate()`` and ``step()`` that allocates nothing per step,
and ``run()`` / ``trace()``, which step through many samples in one compiled
call (:func:`controller_run`).

``Controller.step`` calls the compiled step's entry point for its own
records directly (resolved once, in the constructor): numba's dispatcher
would otherwise work out the types of the records on every call, which costs
several times the step itself.

Fault detection never fires on fault-free readings: the first sample after a
reset is the reference of the spike check, readings at an accelerometer's
clip level do not count as repeats, and the stuck-reading threshold is the
one that can work on the configured sensors
(:func:`scanvib.discrete.sampled.limits`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numba
import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from scanvib.discrete.sampled import (
    CATD,
    CU,
    CVTD,
    M_ACC,
    M_CMD,
    M_HEAD,
    M_VEL,
    N_CTRL,
    N_MEAS,
    DesignRecord,
    DiscreteDesign,
)
from scanvib.errors import ParameterError

__all__ = [
    "HEALTH_DTYPE",
    "Controller",
    "ControllerState",
    "Trace",
    "controller_run",
    "controller_step",
    "is_fault",
    "new_state",
    "reset_state",
]

#: The fault monitor's record: the last good readings [ẋ_t, ẍ_t, ẍ_s] (SI), how many
#: samples ẍ_t and ẍ_s have repeated exactly, their previous raw readings (m/s²),
#: healthy and bad samples in a row, the last finite speed command (m/s), whether
#: the fallback is active and whether a sample has been read since the reset.
HEALTH_DTYPE = np.dtype(
    [
        ("good", "f8", (3,)),
        ("same", "i8", (2,)),
        ("raw", "f8", (2,)),
        ("ok", "i8"),
        ("bad", "i8"),
        ("cmd", "f8"),
        ("fault", "?"),
        ("seen", "?"),
    ],
    align=True,
)


class ControllerState(NamedTuple):
    """Everything :func:`controller_step` changes or reads besides the design.

    Attributes
    ----------
    c : numpy.ndarray
        Controller state c[k], shape (N_CTRL,) (see :mod:`scanvib.discrete.sampled`).
    health : numpy.ndarray
        The fault monitor: one record of :data:`HEALTH_DTYPE`, shape (1,).
    offsets : numpy.ndarray
        Accelerometer offsets [drive, head] to subtract (standstill calibration), m/s².
    work : numpy.ndarray
        Scratch, shape (N_CTRL + N_MEAS,).
    """

    c: np.ndarray
    health: np.ndarray
    offsets: np.ndarray
    work: np.ndarray


class Trace(NamedTuple):
    """What :func:`controller_run` records of each sample k.

    Attributes
    ----------
    u : numpy.ndarray
        Outputs u[k], shape (n,), input units.
    c : numpy.ndarray
        Controller state c[k] before the step (the state u[k] comes from),
        shape (n, N_CTRL); shape (0, N_CTRL) records none.
    fault : numpy.ndarray
        Whether the sensor-fault fallback was active after sample k, bool,
        shape (n,); shape (0,) records none.
    """

    u: np.ndarray
    c: np.ndarray
    fault: np.ndarray


#: A fault monitor right after a reset.
_BLANK_HEALTH = np.zeros(1, HEALTH_DTYPE)


@njit(cache=True)
def reset_state(state: ControllerState, initial_u: float) -> None:
    """Reset ``state`` in place: c = 0 but u_c = ``initial_u``, a blank fault monitor.

    The offsets are kept (they come from a calibration, not from the run).

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> from scanvib.discrete.sampled import design_discrete
    >>> state = new_state(design_discrete(PRESETS["mems"]))
    >>> state.c[:] = 1.0
    >>> reset_state(state, 0.5)
    >>> state.c.tolist()
    [0.0, 0.0, 0.5, 0.0, 0.0, 0.0]
    """
    state.c[:] = 0.0
    state.c[CU] = initial_u
    state.health[0] = _BLANK_HEALTH[0]


def new_state(design: DiscreteDesign | DesignRecord) -> ControllerState:
    """A reset :class:`ControllerState` for ``design``: c = 0 but u_c = its initial u.

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> from scanvib.discrete.sampled import design_discrete
    >>> passive = PRESETS["mems"].with_values("controller", kind="passive")
    >>> state = new_state(design_discrete(passive))
    >>> float(state.c[CU]) == passive.passive_input, bool(state.health[0]["fault"])
    (True, False)
    """
    c = np.zeros(N_CTRL)
    c[CU] = design.initial_u
    health = np.zeros(1, HEALTH_DTYPE)
    if numba.config.DISABLE_JIT:  # plain Python (make mutation) reads its fields as attributes
        health = health.view(np.recarray)
    return ControllerState(c, health, np.zeros(2), np.zeros(N_CTRL + N_MEAS))


@njit(cache=True)
def is_fault(m: np.ndarray, health: np.ndarray, design: DesignRecord) -> bool:
    """Detect a faulty sample: NaN/inf (also a dropped sample), spike or stuck reading.

    A spike is an accelerometer reading more than ``spike`` (m/s²) from the
    last good one, or a velocity reading further from the last good one than
    an acceleration of ``spike`` could carry it since then. The first sample
    after a reset has nothing to jump from: its finite readings are the last
    good ones (a standing offset larger than ``spike`` is not a spike). A
    reading at its clip level (|x| ≥ ``clip``) is saturated, not stuck.
    Updates the repeat counters of the record ``health[0]``.
    """
    hl = health[0]
    if not hl.seen:
        for i in range(3):
            if math.isfinite(m[i]):
                hl.good[i] = m[i]
        hl.seen = True
    bad = not math.isfinite(m[M_CMD])
    for i in range(3):
        if not math.isfinite(m[i]):
            bad = True
    reach = design.spike * design.h * (hl.bad + 1.0)
    if math.isfinite(m[M_VEL]) and abs(m[M_VEL] - hl.good[M_VEL]) > reach:
        bad = True
    for i in range(1, 3):  # the accelerometer channels
        x = m[i]
        if math.isfinite(x) and abs(x - hl.good[i]) > design.spike:
            bad = True
        if x == hl.raw[i - 1] and abs(x) < design.clip[i - 1]:
            hl.same[i - 1] += 1
        else:
            hl.same[i - 1] = 0
        hl.raw[i - 1] = x
        if design.stuck > 0 and hl.same[i - 1] >= design.stuck:
            bad = True
    return bad


@njit(cache=True)
def controller_step(
    design: DesignRecord, state: ControllerState, m: np.ndarray, u_prev: float
) -> float:
    """One controller sample: output u[k] from c[k], then c[k+1] in place.

    Parameters
    ----------
    design : DesignRecord
        The design (:meth:`scanvib.discrete.sampled.DiscreteDesign.record`).
    state : ControllerState
        c[k] (updated to c[k+1]), the fault monitor, the offsets and scratch.
    m : numpy.ndarray
        Raw readings m[k] = [ẋ_t, ẍ_t, ẍ_s, V_cmd] (encoder velocity, drive and
        head accelerometers, speed command), SI units; NaN marks a dropped
        sample. Not modified.
    u_prev : float
        The input applied over the previous sample (for the rate limit).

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

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> from scanvib.discrete.sampled import design_discrete
    >>> d = design_discrete(PRESETS["mems"])
    >>> state = new_state(d)
    >>> m = np.array([0.0, 0.0, 0.0, 0.05])
    >>> u = controller_step(d.record(), state, m, 0.0)
    >>> bool(np.isfinite(u)), bool(state.health[0]["fault"])
    (True, False)
    """
    c, offsets, tmp = state.c, state.offsets, state.work
    hl = state.health[0]
    monitor = design.monitor
    if monitor and is_fault(m, state.health, design):
        hl.ok = 0
        hl.bad += 1
        hl.fault = True
    else:
        hl.ok += 1
        hl.bad = 0
        for i in range(3):
            hl.good[i] = m[i]
        if hl.fault and hl.ok >= design.recover:
            hl.fault = False
    faulted = hl.fault
    # Offset-corrected readings; during a fault, the last good ones (never a bad one).
    mc = tmp[N_CTRL:]
    for j in range(3):
        mc[j] = hl.good[j] if faulted else m[j]
        if not (monitor or math.isfinite(mc[j])):
            mc[j] = 0.0  # unmonitored (passive): a bad reading must not reach the state
    mc[M_ACC] -= offsets[0]
    mc[M_HEAD] -= offsets[1]
    if math.isfinite(m[M_CMD]):  # a non-finite command holds the last finite one
        hl.cmd = m[M_CMD]
    mc[M_CMD] = hl.cmd
    Cu, Du, Fu, Ad, Bd = design.Cu, design.Du, design.Fu, design.Ad, design.Bd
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
    u = min(max(u_free, -design.u_max), design.u_max)
    du = design.rate_max * design.h
    u = min(max(u, u_prev - du), u_prev + du)
    if faulted or (design.anti_windup and u != u_free):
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


@njit(cache=True)
def controller_run(
    design: DesignRecord, state: ControllerState, m: np.ndarray, u_prev: float, trace: Trace
) -> float:
    """:func:`controller_step` over the samples m[k], k = 0 … n-1, in one compiled loop.

    Parameters
    ----------
    design : DesignRecord
        The design (:meth:`scanvib.discrete.sampled.DiscreteDesign.record`).
    state : ControllerState
        Updated in place from c[0] to c[n].
    m : numpy.ndarray
        Raw readings, shape (n, N_MEAS), C-contiguous float64, columns as the
        ``m`` of :func:`controller_step` (SI units, NaN = dropped).
    u_prev : float
        The input applied before sample 0 (for the rate limit).
    trace : Trace
        Filled in place: ``u`` always; ``c`` and ``fault`` unless they have
        length 0.

    Returns
    -------
    float
        The last output u[n-1] (``u_prev`` when n = 0).

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> from scanvib.discrete.sampled import design_discrete
    >>> d = design_discrete(PRESETS["mems"])
    >>> m = np.zeros((3, N_MEAS))
    >>> trace = Trace(np.zeros(3), np.zeros((0, N_CTRL)), np.zeros(3, np.bool_))
    >>> u = controller_run(d.record(), new_state(d), m, 0.0, trace)
    >>> bool(u == trace.u[-1]), trace.fault.tolist()
    (True, [False, False, False])
    """
    keep_c, keep_fault = trace.c.shape[0] > 0, trace.fault.shape[0] > 0
    for k in range(m.shape[0]):
        if keep_c:
            trace.c[k, :] = state.c
        u_prev = controller_step(design, state, m[k], u_prev)
        trace.u[k] = u_prev
        if keep_fault:
            trace.fault[k] = state.health[0].fault
    return u_prev


def _compiled_entry(dispatcher: Any, *args: Any) -> Callable[..., Any]:
    """The compiled entry point of ``dispatcher`` for the types of ``args``, without dispatch.

    Calling it skips numba's type resolution of the arguments (most of the
    cost of a call with records); it must then be called with arguments of
    exactly these types. Compiles, or loads from the cache, when needed.
    With numba off (``NUMBA_DISABLE_JIT=1``) it is the plain function.
    """
    if numba.config.DISABLE_JIT:
        return dispatcher  # type: ignore[no-any-return]
    return dispatcher.compile(tuple(numba.typeof(a) for a in args))


class Controller:
    """The sampled controller as a small object: ``reset()``, ``calibrate()``, ``step()``.

    Parameters
    ----------
    design : DiscreteDesign
        The discretised controller (:func:`scanvib.discrete.sampled.design_discrete`
        or :func:`~scanvib.discrete.sampled.design`).

    Attributes
    ----------
    state : numpy.ndarray
        Controller state c, shape (N_CTRL,).
    offsets : numpy.ndarray
        Accelerometer offsets [drive, head] subtracted from the readings, m/s².
    u : float
        The last output (the initial u after a reset), input units.

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> from scanvib.discrete.sampled import design
    >>> ctrl = Controller(design(PRESETS["paper"], sample_rate=1000.0))
    >>> ctrl.calibrate(drive_acc=[0.01, 0.03], head_acc=[-0.02, 0.0])
    >>> u = ctrl.step(drive_vel=0.0, drive_acc=0.0, head_acc=0.0, command=0.05)
    >>> ctrl.fault
    False
    >>> ctrl.reset()
    >>> ctrl.u
    0.0

    Many samples in one call (rows [ẋ_t, ẍ_t, ẍ_s, V_cmd]) give the outputs one
    ``step()`` per row gives:

    >>> m = np.tile([0.0, 0.0, 0.0, 0.05], (3, 1))
    >>> u = ctrl.run(m)
    >>> ctrl.reset()
    >>> u.tolist() == [ctrl.step(*row) for row in m]
    True
    """

    def __init__(self, design: DiscreteDesign) -> None:
        self.design = design
        self._record = design.record()
        self._kernel_state = new_state(design)
        self.state = self._kernel_state.c
        self.offsets = self._kernel_state.offsets
        self._m = np.zeros(N_MEAS)
        self.u = 0.0
        self._resolve()
        self.reset()

    def _resolve(self) -> None:
        """Look up the compiled step for this object's records (see the module docstring)."""
        args = (self._record, self._kernel_state, self._m, 0.0)
        self._step = _compiled_entry(controller_step, *args)

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        del state["_step"]  # a compiled entry point: looked up again when unpickled
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._resolve()

    def reset(self) -> None:
        """Zero the filters, the reference, the offset tracker and the fault monitor.

        u_c returns to its initial value; the calibrated offsets are kept.
        """
        reset_state(self._kernel_state, self.design.initial_u)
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
        return bool(self._kernel_state.health[0]["fault"])

    def step(self, drive_vel: float, drive_acc: float, head_acc: float, command: float) -> float:
        """Advance one sample with the raw readings (SI units; NaN = missing); return u[k]."""
        m = self._m
        m[M_VEL], m[M_ACC], m[M_HEAD], m[M_CMD] = drive_vel, drive_acc, head_acc, command
        self.u = self._step(self._record, self._kernel_state, m, self.u)
        return self.u

    def run(self, m: ArrayLike) -> np.ndarray:
        """Advance ``len(m)`` samples in one compiled call; return u[k], shape (n,).

        ``m`` has shape (n, 4), rows [ẋ_t, ẍ_t, ẍ_s, V_cmd] as the arguments of
        :meth:`step` (SI units; NaN = missing); the outputs, the state and the
        fault monitor are those of n calls of :meth:`step`, bit for bit.
        """
        return self.trace(m, states=False).u

    def trace(self, m: ArrayLike, states: bool = True) -> Trace:
        """:meth:`run`, also recording the state before and the fault flag after each sample.

        Returns
        -------
        Trace
            ``u`` (n,), ``c`` (n, N_CTRL) the state each u[k] comes from (shape
            (0, N_CTRL) with ``states`` false) and ``fault`` (n,) the value of
            :attr:`fault` after sample k.
        """
        readings = np.ascontiguousarray(m, dtype=np.float64)
        if readings.ndim != 2 or readings.shape[1] != N_MEAS:
            raise ParameterError(
                f"Controller readings m has shape {readings.shape}; allowed: (n, {N_MEAS})"
            )
        n = readings.shape[0]
        out = Trace(np.empty(n), np.empty((n if states else 0, N_CTRL)), np.empty(n, np.bool_))
        self.u = controller_run(self._record, self._kernel_state, readings, float(self.u), out)
        return out

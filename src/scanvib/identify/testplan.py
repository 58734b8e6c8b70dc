"""Excitation test plans for identifying a rig: :func:`make_plan`.

A test plan is a motor input u(t) sampled at the controller rate, written as
a CSV ``t,u``. It is played open loop (the controller is off; u is the
command itself) while the rig logs its sensors (:mod:`scanvib.identify.logs`). The
plan has these parts, in order:

1. **standstill** (1 s, u = 0): the accelerometer offsets are read here;
2. **steps**: four pulses of ±U and ±U/2 (U = ``u_max``). Each accelerates
   until the predicted speed reaches 80 % of ``speed_max``, coasts with
   u = 0 (the speed decays at the rate c_t/m_t, which separates c_t/m_t from
   b_t/m_t), brakes with the opposite input to predicted standstill and
   rests with u = 0 while the head rings down. The pulses alternate in
   direction, so the drive ends near where it started;
3. **chirp**: a logarithmic sine sweep over the band f1..f2 whose amplitude
   grows with frequency so that the predicted speed ripple stays at 80 % of
   the limit (capped at ``u_max`` and at a drive acceleration of
   ``acc_max``, default 1 m/s², because the resonance multiplies it),
   tapered at both ends, then braked to standstill and a rest;
4. **PRBS**: a maximum-length pseudo-random binary sequence, each bit sent
   as a doublet (+A, -A or -A, +A; Manchester code) of half-bit 1/(2 f2),
   so the speed returns to zero after every bit and the drive does not
   wander; amplitude as for the chirp; then a brake, a rest and the tail.

Every part is checked against the drive model of the configuration,
ẋ_t' = -(c_t/m_t) ẋ_t + (b_t/m_t) u (Eq. 1), integrated exactly under the
held input: the predicted |ẋ_t| never exceeds ``speed_max`` and |u| never
exceeds ``u_max``. Give the best guess of b_t/m_t and c_t/m_t you have
(``--set plant.bt_mt=... --set plant.ct_mt=...``); the 20 % margin on the
speed covers a rough guess.

Rig procedure
-------------
1. Write the plan: ``scanvib testplan --out plan.csv --u-max U --speed-max V
   [--band f1:f2] [--duration S] [--rate HZ] [--acc-max A]`` with the
   rig's safe input and speed, a band that brackets the expected head
   resonance (default 1..40 Hz), the rate of the rig's controller loop and
   the best guess of the drive (``--config`` or ``--set plant.bt_mt=...
   --set plant.ct_mt=...``). Choose U so that the drive acceleration of a
   step, (b_t/m_t)·U, is a few m/s²: large enough to break the head loose
   from the dead zone and ring it down several times, small enough that
   the head accelerometer stays well inside its range (the head swings
   about as hard as the step). The sidecar ``plan.json`` lists the parts,
   the predicted peak speed and travel: check the travel against the rig's
   free stroke. 30 s (the default) is enough; several logs may be combined.
2. Put the head on the plate as for a scan, with the drive at rest, and
   play ``u`` open loop at the plan's rate (hold each value for one
   sample), logging every sample: ``t`` (s), ``u`` as applied,
   ``drive_vel`` (encoder, m/s), ``drive_acc`` and ``head_acc``
   (accelerometers, m/s², raw: offsets not removed). Start logging before
   the plan starts so that the standstill part is in the log.
3. Identify: ``scanvib identify rig.csv --out rig.toml --report fit/``
   (several logs may be given; ``--columns`` maps other header names).
4. Check ``fit/report.md`` (overlay, residuals, intervals), then use
   ``--config rig.toml`` with every other command, and ``scanvib replay
   rig.csv --config rig.toml`` to see what the controller would have done.

``scanvib simulate --controller open-loop --input plan.csv`` plays a plan
(or any ``t,u`` CSV) on the simulated rig, with the configured sensors
(:mod:`scanvib.sim.openloop`); ``--log rig.csv`` writes what the rig's sensors
would have logged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from scanvib.config.params import Config
from scanvib.errors import ParameterError
from scanvib.identify.logs import MAX_RATE, VALUE_LIMITS
from scanvib.sim.budget import check_cost, memory_limit, time_limit

__all__ = [
    "ACC_MAX",
    "BRAKE_ALLOWANCE",
    "BYTES_PER_SAMPLE",
    "CHIRP_SHARE",
    "COAST",
    "DEFAULT_BAND",
    "DEFAULT_RATE",
    "MAX_PLAN",
    "MIN_BAND",
    "MIN_DURATION",
    "MIN_REST",
    "SECONDS_PER_SAMPLE",
    "SPEED_LIMIT",
    "SPEED_SHARE",
    "STANDSTILL",
    "U_LIMIT",
    "TestPlan",
    "check_band",
    "check_plan_cost",
    "drive_step",
    "make_plan",
    "min_duration",
    "mls",
    "predict_speed",
    "shortest_duration",
]

#: Share of ``speed_max`` that the plan aims at (the rest is margin for a rough model).
SPEED_SHARE = 0.8
#: Length of the standstill part, s.
STANDSTILL = 1.0
#: Shortest plan, s (the real minimum of a plan, :func:`min_duration`, is often longer).
MIN_DURATION = 10.0
#: Longest plan, s (the largest time a log may hold, :data:`scanvib.identify.logs.VALUE_LIMITS`).
MAX_PLAN = VALUE_LIMITS["t"]
#: Shortest rest after each part, s.
MIN_REST = 0.5
#: Share of the duration given to the chirp, and again to the PRBS.
CHIRP_SHARE = 0.2
#: Time set aside for braking after the chirp and the PRBS, s.
BRAKE_ALLOWANCE = 2.0
#: Rate when neither ``rate`` nor ``controller.sample_rate`` gives one, Hz.
DEFAULT_RATE = 1000.0
#: Largest |u| and speed limit a plan accepts (the ranges of a log's columns u and drive_vel).
U_LIMIT = VALUE_LIMITS["u"]
SPEED_LIMIT = VALUE_LIMITS["drive_vel"]
#: Lowest chirp frequency, Hz.
MIN_BAND = 0.01
#: Default chirp band (f1, f2), Hz.
DEFAULT_BAND = (1.0, 40.0)
#: Peak memory of a plan per sample, bytes (arrays, CSV text; about 3x the measured need).
BYTES_PER_SAMPLE = 400.0
#: Compute time of a plan per sample, s (about 3x the measured 1.3e-5 s).
SECONDS_PER_SAMPLE = 4e-5
#: Coast after each step pulse, s.
COAST = 0.4
#: Default largest drive-acceleration amplitude of the chirp and the PRBS, m/s². At the head's
#: resonance the sweep and the PRBS build up the relative acceleration 10-20 times (light
#: damping); this keeps a ±2 g accelerometer in range for c_s/m_s down to about 0.5 1/s.
ACC_MAX = 1.0


@dataclass(frozen=True)
class TestPlan:
    """A test plan: the input, its parts and the drive model's prediction.

    Attributes
    ----------
    t : numpy.ndarray
        Sample times, s (uniform, from 0).
    u : numpy.ndarray
        Motor input, held over each sample, input units.
    parts : list of (str, float, float)
        Name, start and end time (s) of each part.
    speed : numpy.ndarray
        Predicted drive speed ẋ_t at each sample, m/s.
    position : numpy.ndarray
        Predicted drive position x_t at each sample, m.
    limits : dict
        The limits the plan was built for.
    """

    __test__ = False  # not a pytest class

    t: np.ndarray
    u: np.ndarray
    parts: list[tuple[str, float, float]]
    speed: np.ndarray
    position: np.ndarray
    limits: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """Parts, limits and predicted peaks, for the JSON sidecar."""
        return {
            "limits": self.limits,
            "samples": int(self.t.size),
            "duration_s": float(self.t[-1] + self.t[1] - self.t[0]),
            "parts": [{"name": n, "start_s": a, "end_s": b} for n, a, b in self.parts],
            "predicted_peak_speed_m_s": float(np.max(np.abs(self.speed))),
            "predicted_travel_m": [float(self.position.min()), float(self.position.max())],
            "peak_input": float(np.max(np.abs(self.u))),
        }


def drive_step(bt_mt: float, ct_mt: float, h: float) -> tuple[float, float]:
    """(a, β) of the exact held-input step v[k+1] = a·v[k] + β·u[k] of Eq. (1)."""
    if ct_mt <= 0.0:
        return 1.0, bt_mt * h
    a = math.exp(-ct_mt * h)
    return a, bt_mt / ct_mt * (1.0 - a)


def predict_speed(config: Config, u: np.ndarray, h: float, v0: float = 0.0) -> np.ndarray:
    """Drive speed at each sample under the held input ``u`` (Eq. 1), m/s.

    Element k is the speed at the start of sample k; the result has
    ``u.size + 1`` elements.
    """
    a, b = drive_step(config.plant.bt_mt, config.plant.ct_mt, h)
    v = np.empty(u.size + 1)
    v[0] = v0
    for k in range(u.size):
        v[k + 1] = a * v[k] + b * u[k]
    return v


class _Builder:
    """Appends held-input parts and tracks the predicted speed."""

    def __init__(self, config: Config, h: float) -> None:
        self.config, self.h = config, h
        self.a, self.b = drive_step(config.plant.bt_mt, config.plant.ct_mt, h)
        self.chunks: list[np.ndarray] = []
        self.parts: list[tuple[str, float, float]] = []
        self.n = 0
        self.v = 0.0

    def add(self, name: str, u: np.ndarray) -> None:
        start = self.n
        for value in u:
            self.v = self.a * self.v + self.b * value
        self.chunks.append(np.asarray(u, dtype=float))
        self.n += u.size
        if name:
            self.parts.append((name, start * self.h, self.n * self.h))

    def hold(self, name: str, value: float, seconds: float) -> None:
        self.add(name, np.full(max(0, round(seconds / self.h)), value))

    def run_to(self, level: float, target: float) -> None:
        """Hold ``level`` until the predicted speed reaches ``target`` (same sign), then stop."""
        count, v = 0, self.v
        while abs(v) < abs(target) and count < round(5.0 / self.h):
            v = self.a * v + self.b * level
            count += 1
        self.add("", np.full(max(1, count - 1), level))

    def brake(self, u_max: float) -> None:
        """Bring the predicted speed to zero with at most ``u_max``; the last sample lands on 0."""
        out = []
        while abs(self.v) > 0.0 and len(out) < round(10.0 / self.h):
            exact = -self.a * self.v / self.b  # the input that stops in one sample
            value = float(np.clip(exact, -u_max, u_max))
            out.append(value)
            self.v = 0.0 if value == exact else self.a * self.v + self.b * value
        self.chunks.append(np.asarray(out))
        self.n += len(out)


def mls(order: int) -> np.ndarray:
    """A maximum-length sequence of 0/1 of length 2**order - 1 (Fibonacci LFSR)."""
    taps = {5: (5, 3), 6: (6, 5), 7: (7, 6), 8: (8, 6, 5, 4), 9: (9, 5), 10: (10, 7), 11: (11, 9)}
    if order not in taps:
        raise ParameterError(f"PRBS order {order} is out of range; allowed: 5..11")
    state = [1] * order
    out = np.empty(2**order - 1, dtype=np.int8)
    for i in range(out.size):
        out[i] = state[-1]
        bit = 0
        for tap in taps[order]:
            bit ^= state[tap - 1]
        state = [bit, *state[:-1]]
    return out


def _check(name: str, value: float, low: float, text: str, high: float = math.inf) -> float:
    """``value`` as a float if it is a finite number in (low, high], else one-line refusal."""
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    if not (ok and math.isfinite(value) and low < value <= high):
        raise ParameterError(f"testplan {name} = {value!r} is out of range; allowed: {text}")
    return float(value)


def _rest(duration: float, rate: float, moving: float) -> float:
    """Length of each of the six rests of a plan of ``duration`` s (module docstring), s."""
    h = 1.0 / rate
    n_total = round(duration * rate)
    return (
        n_total * h - STANDSTILL - 2.0 * CHIRP_SHARE * duration - moving - BRAKE_ALLOWANCE
    ) / 6.0


def min_duration(rate: float, moving: float) -> float:
    """The shortest plan (s, rounded up to 0.1 s) whose rests are at least :data:`MIN_REST`.

    ``moving`` is the time the step pulses take without their rests. The
    rests get what is left of the duration after the standstill, the chirp
    and PRBS (each :data:`CHIRP_SHARE` of it), the pulses and their brakes,
    so the minimum solves ``rest(D) = MIN_REST``; it is then checked on the
    sample grid (and raised by 0.1 s until it holds).
    """
    exact = (6.0 * MIN_REST + STANDSTILL + moving + BRAKE_ALLOWANCE) / (1.0 - 2.0 * CHIRP_SHARE)
    duration = max(MIN_DURATION, math.ceil(round(exact * 10.0, 9)) / 10.0)
    for _ in range(1000):
        if _rest(duration, rate, moving) >= MIN_REST:
            break
        duration = round(duration + 0.1, 10)
    return duration


def _check_limits(
    config: Config, u_max: float, speed_max: float, rate: float | None
) -> tuple[float, float, float]:
    """The plan's input and speed limits and its rate (the controller's when not given), checked."""
    u_max = _check("u_max", u_max, 0.0, f"a finite number > 0 and <= {U_LIMIT:g}", U_LIMIT)
    speed_max = _check("speed_max", speed_max, 0.0, f"> 0 and <= {SPEED_LIMIT:g} m/s",
                       SPEED_LIMIT)  # fmt: skip
    if rate is None:
        rate = config.controller.sample_rate or DEFAULT_RATE
    rate = _check("rate", rate, 0.0, f"> 0 and <= {MAX_RATE:g} Hz", MAX_RATE)
    return u_max, speed_max, rate


def make_plan(
    config: Config,
    *,
    u_max: float,
    speed_max: float,
    duration: float = 30.0,
    rate: float | None = None,
    band: tuple[float, float] = DEFAULT_BAND,
    acc_max: float = ACC_MAX,
) -> TestPlan:
    """Build the test plan described in the module docstring.

    Parameters
    ----------
    config : Config
        Its plant's b_t/m_t and c_t/m_t predict the speed.
    u_max : float
        Largest |u|, input units.
    speed_max : float
        Largest predicted |ẋ_t|, m/s.
    duration : float
        Length of the plan, s: at least :func:`min_duration` for these limits
        (never below :data:`MIN_DURATION`), at most :data:`MAX_PLAN`.
    rate : float or None
        Sample rate, Hz, 0 < rate <= :data:`scanvib.identify.logs.MAX_RATE`; ``None``:
        ``controller.sample_rate``, or :data:`DEFAULT_RATE`.
    band : (float, float)
        Chirp band :data:`MIN_BAND` <= f1 < f2 <= rate/4, Hz; f2 also sets the
        PRBS half-bit 1/(2 f2).
    acc_max : float
        Largest drive-acceleration amplitude b_t/m_t·|u| of the chirp and the
        PRBS, m/s² (resonance amplifies them; ``inf``: no limit; default
        :data:`ACC_MAX`).

    Raises
    ------
    ParameterError
        For a limit, duration, rate or band out of range, or a plan too big
        for this machine (:func:`check_plan_cost`, before anything is allocated).
    """
    u_max, speed_max, rate = _check_limits(config, u_max, speed_max, rate)
    duration = _check("duration", duration, 0.0, f"> 0 and <= {MAX_PLAN:g} s", MAX_PLAN)
    if not (isinstance(acc_max, int | float) and acc_max > 0):
        raise ParameterError(f"testplan acc_max = {acc_max!r} is out of range; allowed: > 0")
    f1, f2 = check_band(band, rate)
    n_total = round(duration * rate)
    check_plan_cost(duration, rate)
    h, bt = 1.0 / rate, config.plant.bt_mt
    target = SPEED_SHARE * speed_max
    amp_cap = min(u_max, acc_max / bt)
    b = _Builder(config, h)
    b.hold("standstill", 0.0, STANDSTILL)
    t_chirp = t_prbs = CHIRP_SHARE * duration
    levels = (u_max, -u_max, 0.5 * u_max, -0.5 * u_max)
    # Rest time: what is left after the moves, shared by six rests (4 steps, chirp, PRBS).
    moving = _dry_run_steps(config, h, levels, target, u_max)
    rest = _rest(duration, rate, moving)
    if rest < MIN_REST:
        raise ParameterError(
            f"testplan duration = {duration:g} s is too short for this plan; "
            f"allowed: >= {min_duration(rate, moving):g} s"
        )
    for i, level in enumerate(levels):
        start = b.n
        b.run_to(level, math.copysign(target, level))
        b.hold("", 0.0, COAST)
        b.brake(abs(level))
        b.hold("", 0.0, rest)
        b.parts.append((f"step {i + 1} (u = {level:+.4g})", start * h, b.n * h))
    _add_chirp(b, f1, f2, t_chirp, target, amp_cap, u_max)
    b.hold("", 0.0, rest)
    _add_prbs(b, f2, t_prbs, target, amp_cap, u_max)
    b.hold("", 0.0, rest)
    b.hold("rest", 0.0, (n_total - b.n) * h)
    u = np.concatenate(b.chunks)[:n_total]
    speed = predict_speed(config, u, h)[:-1]
    position = np.concatenate([[0.0], np.cumsum(0.5 * h * (speed[1:] + speed[:-1]))])
    if np.max(np.abs(speed)) > speed_max or np.max(np.abs(u)) > u_max * (1 + 1e-12):
        raise ParameterError("testplan could not keep the limits (internal check failed)")
    limits = {"u_max": u_max, "speed_max_m_s": speed_max, "rate_hz": rate, "band_hz": [f1, f2],
              "acc_max_m_s2": acc_max, "bt_mt": bt, "ct_mt": config.plant.ct_mt}  # fmt: skip
    return TestPlan(h * np.arange(u.size), u, b.parts, speed, position, limits)


def shortest_duration(config: Config, *, u_max: float, speed_max: float,
                      rate: float | None = None) -> float:  # fmt: skip
    """The shortest ``duration`` (s) :func:`make_plan` accepts for these limits.

    Raises
    ------
    ParameterError
        For a limit or rate out of range (as :func:`make_plan`).
    """
    u_max, speed_max, rate = _check_limits(config, u_max, speed_max, rate)
    levels = (u_max, -u_max, 0.5 * u_max, -0.5 * u_max)
    moving = _dry_run_steps(config, 1.0 / rate, levels, SPEED_SHARE * speed_max, u_max)
    return min_duration(rate, moving)


def _dry_run_steps(config: Config, h: float, levels: tuple[float, ...], target: float,
                   u_max: float) -> float:  # fmt: skip
    """Time the step pulses take without their rests, s."""
    b = _Builder(config, h)
    for level in levels:
        b.run_to(level, math.copysign(target, level))
        b.hold("", 0.0, COAST)
        b.brake(abs(level))
    return b.n * h


def _scaled(b: _Builder, shape: np.ndarray, target: float, cap: np.ndarray | float) -> np.ndarray:
    """``shape`` scaled so the predicted speed stays within ``target`` and |u| within ``cap``."""
    v = predict_speed(b.config, shape, b.h, b.v)
    peak = float(np.max(np.abs(v))) or 1.0
    return np.clip(shape * min(1.0, target / peak), -cap, cap)


def _add_chirp(b: _Builder, f1: float, f2: float, seconds: float, target: float,
               amp_cap: float, u_max: float) -> None:  # fmt: skip
    start = b.n
    n = round(seconds / b.h)
    t = np.arange(n) * b.h
    growth = math.log(f2 / f1) / seconds
    freq = f1 * np.exp(growth * t)
    phase = 2.0 * np.pi * f1 * (np.exp(growth * t) - 1.0) / growth
    # Speed ripple of a sine of amplitude A at ω (ω ≫ c_t/m_t): b_t/m_t·A/ω; keep it at target.
    amp = np.minimum(target * 2.0 * np.pi * freq / b.config.plant.bt_mt, amp_cap)
    taper = np.minimum(1.0, np.minimum(t, seconds - t) / (0.1 * seconds))
    shape = amp * taper * np.sin(phase)
    u = _scaled(b, shape, target, amp_cap)
    b.add("", u)
    b.brake(u_max)
    b.parts.append((f"chirp {f1:g}-{f2:g} Hz", start * b.h, b.n * b.h))


def _add_prbs(b: _Builder, f2: float, seconds: float, target: float, amp_cap: float,
              u_max: float) -> None:  # fmt: skip
    start = b.n
    half = max(1, round(1.0 / (2.0 * f2 * b.h)))
    bits = max(1, round(seconds / (2 * half * b.h)))
    order = min(11, max(5, math.ceil(math.log2(bits + 1))))
    seq = np.resize(mls(order), bits) * 2.0 - 1.0
    doublets = np.repeat(np.column_stack([seq, -seq]).ravel(), half)
    amp = min(amp_cap, target / (b.config.plant.bt_mt * half * b.h))
    u = _scaled(b, amp * doublets, target, amp_cap)
    b.add("", u)
    b.brake(u_max)
    b.parts.append((f"PRBS (order {order}, half-bit {half * b.h * 1e3:.3g} ms)", start * b.h,
                    b.n * b.h))  # fmt: skip


def check_band(band: tuple[float, float], rate: float | None = None) -> tuple[float, float]:
    """Check a chirp band (f1, f2) in Hz: ``MIN_BAND <= f1 < f2``, and ``f2 <= rate/4`` if given.

    Raises
    ------
    ParameterError
        One line naming the band and the allowed range (reversed, NaN,
        infinite, negative, zero or too high bands alike).
    """
    try:
        f1, f2 = (float(f) for f in band)
    except (TypeError, ValueError):
        raise ParameterError(
            f"testplan band = {band!r} is invalid; allowed: two frequencies F1:F2 in Hz"
        ) from None
    top = math.inf if rate is None else 0.25 * rate
    top_text = "" if rate is None else f" <= rate/4 = {top:g} Hz"
    if not (math.isfinite(f1) and math.isfinite(f2) and MIN_BAND <= f1 < f2 <= top):
        raise ParameterError(
            f"testplan band = {f1:g}:{f2:g} Hz is out of range; "
            f"allowed: {MIN_BAND:g} Hz <= f1 < f2{top_text} (finite)"
        )
    return f1, f2


def check_plan_cost(duration: float, rate: float) -> None:
    """Refuse a plan whose samples would take more memory or time than the machine allows.

    Raises
    ------
    ParameterError
        From :func:`scanvib.sim.budget.check_cost`, naming the duration and rate.
    """
    n = duration * rate
    largest = min(memory_limit() / BYTES_PER_SAMPLE, time_limit() / SECONDS_PER_SAMPLE)
    check_cost(
        f"testplan duration = {duration:g} s at rate = {rate:g} Hz ({n:.3g} samples)",
        nbytes=n * BYTES_PER_SAMPLE,
        seconds=n * SECONDS_PER_SAMPLE,
        allowed=f"duration × rate <= {largest:.3g} samples on this machine",
    )

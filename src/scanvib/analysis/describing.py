"""The dead zone's describing function against the loop's frequency response.

The dead zone of Eq. (3) is f = g − ψ(g) with ψ(g) = clip(g, −d, d), so the
nonlinear loop is the *linear* closed loop (f = g) driven by the head
disturbance δ = −ψ(g) (``disturbance`` of :mod:`scanvib.model.linear`). With
L(jω) the linear loop's response from δ to g = −(c_s/m_s)·x̃̇_s − (k_s/m_s)·x̃_s,
the part seen by the dead zone (input g, output f) is G(jω) = L/(1 + L), and a
sinusoid g = A·cos ωt closes the loop to first harmonic when

    G(jω)·N(A) = 1,   N(A) = 1 − (2/π)[asin(d/A) + (d/A)·√(1 − (d/A)²)]  (A > d)

i.e. Im L(jω) = 0 and L(jω) = −1/(1 − N(A)) ≤ −1: a crossing of the negative
real axis left of −1 (:func:`describing_function`). As A grows from d to ∞,
−1/(1 − N(A)) runs from −1 to −∞; the cycle is stable (Loeb) when the Nyquist
curve crosses the axis upwards (dIm L/dω > 0). For a sampled controller L is
the steady-state response of the hybrid loop to e^{jωt} at the fundamental
(continuous plant, exact ZOH sampling of the measurements as the simulator
takes them, the held input's fundamental (1 − e^{−jωh})/(jωh)): see
:func:`loop_response`.

The cycle of the paper's design is a stick-slip relaxation (the head sticks
for most of each half period), far from a sinusoid, and the describing
function misplaces it (1.49 Hz predicted, 0.95 Hz simulated). The verdict,
frequency and amplitude therefore come from a periodic-orbit search on the
simulator's own loop (:mod:`scanvib.analysis.orbits`), seeded with the
describing function's orbit: :func:`scanvib.analysis.limit_cycles.predict_limit_cycle`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from scanvib.config.params import Config
from scanvib.discrete.sample_rate import sampled_loop_matrix, sampled_loop_states
from scanvib.discrete.sampled import N_CTRL, design_discrete
from scanvib.errors import ParameterError
from scanvib.model.linear import closed_loop_model, plant_model, transfer

__all__ = [
    "DescribingFunction",
    "deadzone_gain",
    "describing_function",
    "loop_response",
]

#: Frequency grid of the axis-crossing search, rad/s (refined by bisection).
_OMEGA = np.logspace(-2, 4, 6001)


def deadzone_gain(amplitude: float | np.ndarray, d: float) -> float | np.ndarray:
    """Describing function N(A) of the dead zone of half width ``d`` (1, gain).

    N(A) = 1 − (2/π)[asin(d/A) + (d/A)√(1 − (d/A)²)] for A > d, 0 for A ≤ d.

    Parameters
    ----------
    amplitude : float or array_like
        Amplitude A of the sinusoidal input g, in m/s².
    d : float
        Half width of the dead zone, in m/s².

    Examples
    --------
    >>> float(deadzone_gain(0.9, 0.9)), round(float(deadzone_gain(1.8, 0.9)), 4)
    (0.0, 0.391)
    """
    a = np.asarray(amplitude, dtype=float)
    r = np.clip(d / np.maximum(a, 1e-300), 0.0, 1.0)
    n = 1.0 - (2.0 / np.pi) * (np.arcsin(r) + r * np.sqrt(1.0 - r * r))
    n = np.where(a > d, n, 0.0)
    return float(n) if n.ndim == 0 else n


def _amplitude_for_gain(n: float, d: float) -> float:
    """The A > d with N(A) = n (0 < n < 1), by bisection on the increasing N."""
    lo, hi = d, 2.0 * d
    while deadzone_gain(hi, d) < n:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if deadzone_gain(mid, d) < n else (lo, mid)
    return 0.5 * (lo + hi)


def _g_row(config: Config, states: tuple[str, ...]) -> np.ndarray:
    p = config.plant
    row = np.zeros(len(states))
    row[states.index("rel_pos")] = -p.ks_ms
    row[states.index("rel_vel")] = -p.cs_ms
    return row


def _continuous(config: Config) -> Any:
    m = closed_loop_model(config)
    b = m.B[:, [m.inputs.index("disturbance")]]
    rows = {
        "g": _g_row(config, m.states),
        "speed_error": np.eye(len(m.states))[m.states.index("drive_vel")],
        "rel_pos": np.eye(len(m.states))[m.states.index("rel_pos")],
    }
    return lambda omega: {k: transfer(m.A, b, r[None, :], 0.0, omega) for k, r in rows.items()}


def _sampled(config: Config) -> Any:
    design = design_discrete(config)
    h, delay = design.period, bool(config.controller.delay)
    p = plant_model(config)
    n, iu, idist = p.A.shape[0], p.input_index("u"), p.input_index("disturbance")
    A, bu, bd = p.A, p.B[:, iu], p.B[:, idist]
    Z = sampled_loop_matrix(config, design, delay)
    keep = sampled_loop_states(design, n)
    held = keep.index(n + N_CTRL)
    # Forcing of one period by δ = e^{jωt}: plant ∫₀ʰ e^{A(h−τ)} e^{jωτ} dτ b_δ = (jωI − A)⁻¹
    # (e^{jωh} − e^{Ah}) b_δ; the head accelerometer reads δ at the sample (x̃̈_s has it).
    from scipy.linalg import expm

    eAh = expm(A * h)
    head = np.zeros(design.Bd.shape[1])
    head[2] = p.D[p.output_index("rel_acc"), idist]
    ctrl_force = design.Bd @ head
    g_row = _g_row(config, p.states)
    return lambda omega: _hybrid(omega, (A, bu, bd, eAh, h), (Z, keep, held, ctrl_force), g_row)


def _hybrid(omega: np.ndarray, plant: tuple, loop: tuple, g_row: np.ndarray) -> dict[str, Any]:
    A, bu, bd, eAh, h = plant
    Z, keep, held, ctrl_force = loop
    n = A.shape[0]
    z = np.exp(1j * omega * h)
    res = np.linalg.inv(1j * omega[:, None, None] * np.eye(n) - A)  # (jωI − A)⁻¹ per ω
    force = np.zeros((omega.size, len(keep)), dtype=complex)
    force[:, :n] = (res @ (z[:, None] * bd - eAh @ bd)[..., None])[..., 0]
    full = np.zeros(n + N_CTRL + 2)
    full[n : n + N_CTRL] = ctrl_force
    force[:, n:] += full[keep[n:]]
    ph = np.linalg.solve(z[:, None, None] * np.eye(Z.shape[0]) - Z, force[..., None])[..., 0]
    # The input applied over [kh, (k+1)h) is held at k + 1: its staircase's fundamental.
    u1 = ph[:, held] * z * (1.0 - 1.0 / z) / (1j * omega * h)
    x1 = res @ (bd[None, :] + u1[:, None] * bu[None, :])[..., None]
    x1 = x1[..., 0]
    return {
        "g": x1 @ g_row,
        "speed_error": x1[:, 0],  # the plant's states: [ẋ_t, x̃_s, x̃̇_s]
        "rel_pos": x1[:, 1],
    }


def loop_response(config: Config, omega: np.ndarray) -> dict[str, np.ndarray]:
    """Fundamental responses of the linear loop (f = g) to the head disturbance δ = e^{jωt}.

    Continuous controller: C(jωI − A)⁻¹B of :func:`scanvib.model.linear.closed_loop_model`.
    Sampled (``controller.sample_rate`` > 0): the steady state of the hybrid loop,
    z[k] = (e^{jωh}I − Z)⁻¹ F(ω) e^{jωkh} with Z of
    :func:`scanvib.discrete.sample_rate.sampled_loop_matrix` and F the forcing of one
    period, then the plant's continuous response to δ and to the held input's fundamental.

    Parameters
    ----------
    config : Config
        The design.
    omega : array_like
        Angular frequencies, rad/s (> 0).

    Returns
    -------
    dict
        ``g`` (L(jω), m/s² per m/s²), ``speed_error`` (ẋ_t − v_td, m/s per m/s²),
        ``rel_pos`` (x̃_s, m per m/s²), complex arrays over ω.

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> r = loop_response(PRESETS["paper"], np.array([1e-3]))
    >>> round(float(r["g"][0].real), 4)  # a static push on the head is held by the strip
    -1.0
    """
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    return _response(config)(omega)


def _response(config: Config) -> Any:
    """ω ↦ :func:`loop_response` of ``config`` (the matrices built once)."""
    return _sampled(config) if config.controller.sample_rate > 0 else _continuous(config)


@dataclass(frozen=True)
class DescribingFunction:
    """A first-harmonic solution G(jω)N(A) = 1 (:func:`describing_function`).

    Attributes
    ----------
    frequency_hz : float
        ω/2π, in Hz.
    g_amplitude : float
        A, amplitude of g at the dead zone's input, m/s².
    gain : float
        N(A), the dead zone's describing function there (1).
    speed_error_amplitude : float
        Amplitude of ẋ_t − v_td, m/s.
    rel_pos_amplitude : float
        Amplitude of x̃_s, m.
    stable : bool
        Loeb's criterion: the Nyquist curve of L crosses the axis upwards.
    """

    frequency_hz: float
    g_amplitude: float
    gain: float
    speed_error_amplitude: float
    rel_pos_amplitude: float
    stable: bool

    def to_dict(self) -> dict[str, Any]:
        """The JSON-ready form (units in the attribute names' docs)."""
        return asdict(self)


def describing_function(config: Config) -> list[DescribingFunction]:
    """Every first-harmonic solution of the dead-zone loop, lowest frequency first.

    Crossings of the negative real axis by L(jω) left of −1 (module docstring),
    located on a log grid of 10⁻²..10⁴ rad/s and refined by bisection.

    Raises
    ------
    ParameterError
        Unless the plant's friction law is ``deadzone`` (not linearised).

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> [round(s.frequency_hz, 2) for s in describing_function(PRESETS["paper"])]
    [1.49]
    >>> describing_function(PRESETS["paper"].with_values("controller", kind="passive"))
    []
    """
    p = config.plant
    if p.linear or p.friction != "deadzone":
        law = "linear" if p.linear else repr(p.friction)
        raise ParameterError(
            f"plant.friction = {law} has no dead-zone describing function; allowed: "
            "'deadzone' with plant.linear = false"
        )
    w = _OMEGA
    if config.controller.sample_rate > 0:
        w = w[w < 0.9 * math.pi * config.controller.sample_rate]  # below Nyquist
    response = _response(config)
    L = response(w)["g"]
    found = []
    for k in np.nonzero(np.sign(L[:-1].imag) != np.sign(L[1:].imag))[0]:
        lo, hi = w[k], w[k + 1]
        if not (L[k].real < -1.0 or L[k + 1].real < -1.0):
            continue
        s_lo = np.sign(L[k].imag)
        for _ in range(60):
            mid = math.sqrt(lo * hi)
            lm = response(np.array([mid]))["g"][0]
            lo, hi = (mid, hi) if np.sign(lm.imag) == s_lo else (lo, mid)
        w0 = math.sqrt(lo * hi)
        r = response(np.array([w0]))
        l0 = float(r["g"][0].real)
        if l0 >= -1.0:
            continue
        n = 1.0 + 1.0 / l0  # N(A) = 1 − N_ψ(A), N_ψ = −1/L
        a = _amplitude_for_gain(n, p.d)
        delta = (1.0 - n) * a  # |δ₁| = first harmonic of ψ(g)
        found.append(
            DescribingFunction(
                frequency_hz=w0 / (2.0 * math.pi),
                g_amplitude=a,
                gain=n,
                speed_error_amplitude=float(abs(r["speed_error"][0]) * delta),
                rel_pos_amplitude=float(abs(r["rel_pos"][0]) * delta),
                stable=bool(L[k + 1].imag > L[k].imag),
            )
        )
    return found

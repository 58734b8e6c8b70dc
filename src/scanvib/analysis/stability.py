"""Exact linear analysis of a design: poles, G_s, Routh-Hurwitz, margins, responses.

Everything here is computed from the linearised loop of :mod:`scanvib.model.linear`
(Eqs. 1, 2, 5, 10-12, 17 with f = g). The exact stability answer is the sign
of the largest real part of the closed-loop poles; the paper's own quantities
(the quartic of Eq. 14, A_z of Eq. 16, A_β and B_β of Eq. 21) are provided
beside it so that the paper's argument can be checked.

Units: poles and frequencies in rad/s (Hz where named ``_hz``), phases in
degrees, gains as plain ratios (``_db`` in decibels).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np
from scipy.optimize import brentq

from scanvib.config.params import Config
from scanvib.model.linear import closed_loop_model, controller_model, loop_gain_model, transfer

#: Default frequency grid of the responses and the margin search, in rad/s.
DEFAULT_OMEGA = np.logspace(-2, 5, 4001)


# ---------------------------------------------------------------- poles


@dataclass(frozen=True)
class Pole:
    """One pole p with its damping ratio and natural frequency.

    Attributes
    ----------
    value : complex
        The pole p, in rad/s.
    damping : float
        ζ = −Re(p)/|p| (1 for a stable real pole, negative if unstable; NaN at p = 0).
    natural_frequency : float
        ω_n = |p|, in rad/s.
    """

    value: complex
    damping: float
    natural_frequency: float

    @classmethod
    def of(cls, p: complex) -> Pole:
        """Build from a complex pole value."""
        p = complex(p)
        wn = abs(p)
        zeta = -p.real / wn if wn > 0.0 else math.nan
        return cls(p, zeta, wn)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: re, im (rad/s), damping, natural frequency (rad/s and Hz)."""
        return {
            "re": self.value.real,
            "im": self.value.imag,
            "damping": self.damping,
            "natural_frequency_rad_s": self.natural_frequency,
            "natural_frequency_hz": self.natural_frequency / (2.0 * math.pi),
        }


def closed_loop_poles(config: Config) -> list[Pole]:
    """Poles of the linearised closed loop, sorted by real part (most negative first)."""
    return [Pole.of(p) for p in closed_loop_model(config).poles()]


def dominant_pole(poles: list[Pole]) -> Pole:
    """The slowest pole: the largest real part (of a conjugate pair, the one with Im ≥ 0)."""
    return max(poles, key=lambda p: (p.value.real, p.value.imag))


def max_real_part(config: Config) -> float:
    """Largest real part of the closed-loop poles, in 1/s (< 0 means stable)."""
    return float(np.max(closed_loop_model(config).poles().real))


def is_stable(config: Config) -> bool:
    """Exact verdict: every closed-loop pole lies strictly in the left half plane."""
    return max_real_part(config) < 0.0


# ---------------------------------------------------------------- the paper's G_s


def gs_coefficients(config: Config) -> dict[str, float]:
    """Coefficients A₁..A₄ of the quartic of G_s (Eq. 14).

    A₄ = c_s/m_s + α + 2/T, A₃ = k_s/m_s + 2(c_s/m_s)/T + 1/T²,
    A₂ = 2(k_s/m_s)/T + (c_s/m_s)/T², A₁ = (k_s/m_s)/T² (units 1/s^(5-i)).
    """
    p, c = config.plant, config.controller
    ks, cs, alpha, T = p.ks_ms, p.cs_ms, c.alpha, c.T
    return {
        "A1": ks / T**2,  # Eq. (14)
        "A2": 2.0 * ks / T + cs / T**2,  # Eq. (14)
        "A3": ks + 2.0 * cs / T + 1.0 / T**2,  # Eq. (14)
        "A4": cs + alpha + 2.0 / T,  # Eq. (14)
    }


def gs_poles(config: Config) -> np.ndarray:
    """Poles of G_s: roots of s⁴ + A₄s³ + A₃s² + A₂s + A₁ (Eq. 14), in rad/s."""
    a = gs_coefficients(config)
    roots = np.roots([1.0, a["A4"], a["A3"], a["A2"], a["A1"]]).astype(complex)
    return roots[np.lexsort((roots.imag, roots.real))]


def gs_response(config: Config, omega: np.ndarray) -> np.ndarray:
    """G_s(jω) = (Ts+1)² / (T²(s⁴ + A₄s³ + A₃s² + A₂s + A₁)) (Eq. 13), in s²."""
    a, T = gs_coefficients(config), config.controller.T
    s = 1j * np.asarray(omega, dtype=float)
    return (T * s + 1.0) ** 2 / (
        T**2 * (s**4 + a["A4"] * s**3 + a["A3"] * s**2 + a["A2"] * s + a["A1"])
    )


@dataclass(frozen=True)
class RouthVerdict:
    """The Routh-Hurwitz test of s⁴ + A₄s³ + A₃s² + A₂s + A₁.

    Attributes
    ----------
    conditions : dict
        Condition text → value of its left-hand side; each must be > 0.
    holds : bool
        True iff every condition holds (necessary and sufficient for all roots
        in the open left half plane). Evaluated in exact rational arithmetic on
        the given floating-point coefficients.
    """

    conditions: dict[str, float]
    holds: bool

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "conditions": {k: {"value": v, "holds": v > 0.0} for k, v in self.conditions.items()},
            "holds": self.holds,
        }


def routh_hurwitz_quartic(A1: float, A2: float, A3: float, A4: float) -> RouthVerdict:
    """Exact Routh-Hurwitz verdict for s⁴ + A₄s³ + A₃s² + A₂s + A₁.

    The conditions are A₁, A₂, A₃, A₄ > 0, A₄A₃ − A₂ > 0 and
    (A₄A₃ − A₂)A₂ − A₄²A₁ > 0. Positive coefficients alone are necessary but
    not sufficient. The signs are decided with :class:`fractions.Fraction`, so
    rounding cannot flip them.
    """
    a1, a2, a3, a4 = (Fraction(float(v)) for v in (A1, A2, A3, A4))
    h2 = a4 * a3 - a2
    h3 = h2 * a2 - a4 * a4 * a1
    exact = {
        "A1 > 0": a1,
        "A2 > 0": a2,
        "A3 > 0": a3,
        "A4 > 0": a4,
        "A4*A3 - A2 > 0": h2,
        "(A4*A3 - A2)*A2 - A4^2*A1 > 0": h3,
    }
    return RouthVerdict({k: float(v) for k, v in exact.items()}, all(v > 0 for v in exact.values()))


def gs_routh(config: Config) -> RouthVerdict:
    """Routh-Hurwitz verdict for the quartic of G_s of this design."""
    a = gs_coefficients(config)
    return routh_hurwitz_quartic(a["A1"], a["A2"], a["A3"], a["A4"])


def companion_matrix(A1: float, A2: float, A3: float, A4: float) -> np.ndarray:
    """A_z of Eq. (16): the companion matrix of Eq. (14) (docs/model.md, section 7).

    Ones on the superdiagonal, last row [−A₁, −A₂, −A₃, −A₄]; its
    characteristic polynomial is the quartic of Eq. (14).
    """
    Az = np.zeros((4, 4))
    Az[0, 1] = Az[1, 2] = Az[2, 3] = 1.0
    Az[3] = [-A1, -A2, -A3, -A4]  # Eq. (16)
    return Az


def a_z(config: Config) -> np.ndarray:
    """A_z (Eq. 16) of this design."""
    a = gs_coefficients(config)
    return companion_matrix(a["A1"], a["A2"], a["A3"], a["A4"])


def is_hurwitz(M: np.ndarray) -> bool:
    """True iff every eigenvalue of the square matrix M has a negative real part."""
    return bool(np.max(np.linalg.eigvals(M).real) < 0.0)


def error_dynamics(config: Config) -> tuple[np.ndarray, np.ndarray]:
    """A_β and B_β of Eq. (21), for x_β = diag(1, 1/β)[x̃̇_t, x̃̈_t]ᵀ.

    Derived (Appendix B, signs rebuilt): with Eq. (17) substituted,
    ẋ_β = (A_β + βB_β) x_β + β⁻¹C z + β⁻¹D V_td with

        A_β = [[0, 0], [−c_t/m_t, α − c_t/m_t]],   B_β = [[0, 1], [−1, −3]]

    (A_β in 1/s; B_β dimensionless). See :mod:`scanvib.analysis.theorem1` for C, D.
    """
    ct, alpha = config.plant.ct_mt, config.controller.alpha
    A_beta = np.array([[0.0, 0.0], [-ct, alpha - ct]])  # Eq. (21)
    B_beta = np.array([[0.0, 1.0], [-1.0, -3.0]])  # Eq. (21)
    return A_beta, B_beta


# ---------------------------------------------------------------- frequency responses


def loop_gain(config: Config, omega: np.ndarray) -> np.ndarray:
    """L(jω) of the loop broken at u, with 1 + L = 0 on the closed-loop poles."""
    m = loop_gain_model(config)
    return transfer(m.A, m.B, m.C, float(m.D[0, 0]), omega)


def estimator_response(config: Config, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Relative-velocity estimate w against an ideal differentiator, both from x̃_s.

    Returns
    -------
    estimator : numpy.ndarray
        W(jω)/X̃_s(jω) = (jω)² · [x̃̈_s → w] of the controller (Eq. 11), which
        equals jω (jωT/(jωT+1))², in 1/s.
    ideal : numpy.ndarray
        jω, the exact relative velocity.
    """
    omega = np.asarray(omega, dtype=float)
    c = config.with_values("controller", kind="paper")
    acc_to_w = controller_model(c).frequency_response(omega, "velocity_estimate", "rel_acc")
    return (1j * omega) ** 2 * acc_to_w, 1j * omega


def disturbance_response(config: Config, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Disturbance δ on the detection unit → relative acceleration x̃̈_s.

    Returns (passive, controlled): the plant alone with the input held
    (open loop) and the closed loop of ``config`` with ``kind = 'paper'``.
    Both are dimensionless (m/s² per m/s²).
    """
    passive = closed_loop_model(config.with_values("controller", kind="passive"))
    closed = closed_loop_model(config.with_values("controller", kind="paper"))
    return (
        passive.frequency_response(omega, "rel_acc", "disturbance"),
        closed.frequency_response(omega, "rel_acc", "disturbance"),
    )


# ---------------------------------------------------------------- margins


@dataclass(frozen=True)
class Margins:
    """Stability margins of the loop broken at u.

    Attributes
    ----------
    gain_margin : float
        1/|L(jω_pc)| at the phase crossover nearest to 0 dB (inf if none).
    phase_crossover : float
        ω_pc, where ∠L = −180°, in rad/s (NaN if none).
    phase_margin : float
        180° + ∠L(jω_gc), wrapped to (−180°, 180°], at the gain crossover of
        smallest |margin| (inf if |L| never crosses 1), in degrees.
    gain_crossover : float
        ω_gc, where |L| = 1, in rad/s (NaN if none).
    modulus_margin : float
        min over the grid of |1 + L(jω)|: the distance of the Nyquist curve from −1.
    modulus_frequency : float
        The grid frequency where that minimum occurs, in rad/s (the top of the
        grid if the distance is still shrinking there, as when L → 0).
    all_phase_crossovers, all_gain_crossovers : tuple of float
        Every crossing found in the search range, in rad/s.
    """

    gain_margin: float
    phase_crossover: float
    phase_margin: float
    gain_crossover: float
    modulus_margin: float
    modulus_frequency: float
    all_phase_crossovers: tuple[float, ...]
    all_gain_crossovers: tuple[float, ...]

    @property
    def gain_margin_db(self) -> float:
        """Gain margin in dB."""
        return 20.0 * math.log10(self.gain_margin) if self.gain_margin > 0 else -math.inf

    @property
    def delay_margin(self) -> float:
        """Extra loop delay that would destabilise: PM (rad) / ω_gc, in s."""
        if not (math.isfinite(self.phase_margin) and self.gain_crossover > 0):
            return math.inf
        return math.radians(self.phase_margin) / self.gain_crossover

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form with units in the keys."""
        return {
            "gain_margin": self.gain_margin,
            "gain_margin_db": self.gain_margin_db,
            "phase_crossover_rad_s": self.phase_crossover,
            "phase_margin_deg": self.phase_margin,
            "gain_crossover_rad_s": self.gain_crossover,
            "delay_margin_s": self.delay_margin,
            "modulus_margin": self.modulus_margin,
            "modulus_frequency_rad_s": self.modulus_frequency,
            "all_phase_crossovers_rad_s": list(self.all_phase_crossovers),
            "all_gain_crossovers_rad_s": list(self.all_gain_crossovers),
            "loop_broken_at": "motor input u (1 + L = 0 on the closed-loop poles)",
        }


def _crossings(f: Any, omega: np.ndarray, values: np.ndarray, keep: Any = None) -> list[float]:
    """Refined roots of f(ω) between grid points where ``values`` changes sign."""
    roots = []
    for i in np.nonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0)[0]:
        w = brentq(f, omega[i], omega[i + 1], xtol=1e-14, rtol=1e-13)
        if keep is None or keep(w):
            roots.append(float(w))
    return roots


def stability_margins(config: Config, omega: np.ndarray | None = None) -> Margins:
    """Gain, phase and modulus margins of the loop broken at u.

    The crossings are bracketed on a logarithmic grid (``omega``, rad/s;
    default 10⁻² to 10⁵ rad/s) and refined with Brent's method: the gain
    crossover on |L(jω)| − 1, the phase crossover on Im L(jω) with Re L < 0.
    Of several crossings the one nearest to instability is reported (as
    python-control does: smallest |log GM| and smallest |PM|). The phase
    margin follows python-control's sign convention, so a loop with several
    gain crossovers can be stable with a negative value there; the pole
    verdict (:func:`is_stable`) is the exact answer.
    """
    omega = DEFAULT_OMEGA if omega is None else np.asarray(omega, dtype=float)
    m = loop_gain_model(config)
    d = float(m.D[0, 0])

    def gain_at(w: float) -> complex:
        return complex(transfer(m.A, m.B, m.C, d, np.array([w]))[0])

    Lw = transfer(m.A, m.B, m.C, d, omega)
    wgc = _crossings(lambda w: abs(gain_at(w)) - 1.0, omega, np.abs(Lw) - 1.0)
    wpc = _crossings(
        lambda w: gain_at(w).imag, omega, Lw.imag, keep=lambda w: gain_at(w).real < 0.0
    )
    gms = [1.0 / abs(gain_at(w)) for w in wpc]
    pms = [float(np.remainder(np.degrees(np.angle(gain_at(w))), 360.0) - 180.0) for w in wgc]
    if gms:
        k = int(np.argmin([abs(math.log(g)) for g in gms]))
        gm, w_pc = gms[k], wpc[k]
    else:
        gm, w_pc = math.inf, math.nan
    if pms:
        k = int(np.argmin(np.abs(pms)))
        pm, w_gc = pms[k], wgc[k]
    else:
        pm, w_gc = math.inf, math.nan
    return Margins(
        gain_margin=gm,
        phase_crossover=w_pc,
        phase_margin=pm,
        gain_crossover=w_gc,
        modulus_margin=float(np.min(np.abs(1.0 + Lw))),
        modulus_frequency=float(omega[int(np.argmin(np.abs(1.0 + Lw)))]),
        all_phase_crossovers=tuple(wpc),
        all_gain_crossovers=tuple(wgc),
    )

"""Exact linear analysis of a design: poles, G_s, Routh-Hurwitz, margins, responses.

Everything here is computed from the linearised loop of :mod:`scanvib.model.linear`
(Eqs. 1, 2, 5, 10-12, 17 with f = g). The exact stability answer is the sign
of the largest real part of the closed-loop poles; the paper's own quantities
(the quartic of Eq. 14, A_z of Eq. 16, A_β and B_β of Eq. 21) are provided
beside it so that the paper's argument can be checked.

The margins (:func:`stability_margins`, from :mod:`scanvib.analysis.margins`)
build on python-control's ``control.stability_margins``. The poles and the
frequency responses are NumPy's, for the reasons measured in
:mod:`scanvib.model.linear`.

Units: poles and frequencies in rad/s (Hz where named ``_hz``), phases in
degrees, gains as plain ratios (``_db`` in decibels).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np

from scanvib.analysis.margins import DEFAULT_OMEGA, Margins, control_candidates, stability_margins
from scanvib.config.params import Config
from scanvib.model.linear import closed_loop_model, controller_model, loop_gain_model, transfer

__all__ = [
    "DEFAULT_OMEGA",
    "Margins",
    "Pole",
    "RouthVerdict",
    "a_z",
    "closed_loop_poles",
    "companion_matrix",
    "control_candidates",
    "disturbance_response",
    "dominant_pole",
    "error_dynamics",
    "estimator_response",
    "gs_coefficients",
    "gs_poles",
    "gs_response",
    "gs_routh",
    "is_hurwitz",
    "is_stable",
    "loop_gain",
    "max_real_part",
    "routh_hurwitz_quartic",
    "stability_margins",
]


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

    Examples
    --------
    >>> from scanvib.analysis.stability import Pole
    >>> Pole.of(-3.0 + 4.0j)
    Pole(value=(-3+4j), damping=0.6, natural_frequency=5.0)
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
    """Poles of the linearised closed loop, sorted by real part (most negative first).

    Examples
    --------
    >>> from scanvib.analysis.stability import closed_loop_poles
    >>> from scanvib.config.params import Config
    >>> slowest = closed_loop_poles(Config())[-1]
    >>> round(slowest.value.real, 4), slowest.damping
    (-7.0611, 1.0)
    """
    return [Pole.of(p) for p in closed_loop_model(config).poles()]


def dominant_pole(poles: list[Pole]) -> Pole:
    """The slowest pole: the largest real part (of a conjugate pair, the one with Im ≥ 0).

    Examples
    --------
    >>> from scanvib.analysis.stability import Pole, dominant_pole
    >>> dominant_pole([Pole.of(-5.0), Pole.of(-1.0 - 2.0j), Pole.of(-1.0 + 2.0j)]).value
    (-1+2j)
    """
    return max(poles, key=lambda p: (p.value.real, p.value.imag))


def max_real_part(config: Config) -> float:
    """Largest real part of the closed-loop poles, in 1/s (< 0 means stable).

    Examples
    --------
    >>> from scanvib.analysis.stability import max_real_part
    >>> from scanvib.config.params import Config
    >>> round(max_real_part(Config()), 4)
    -7.0611
    """
    return float(np.max(closed_loop_model(config).poles().real))


def is_stable(config: Config) -> bool:
    """Exact verdict: every closed-loop pole lies strictly in the left half plane.

    Examples
    --------
    >>> from scanvib.analysis.stability import is_stable
    >>> from scanvib.config.params import Config
    >>> is_stable(Config()), is_stable(Config().with_values("controller", kind="passive"))
    (True, True)
    """
    return max_real_part(config) < 0.0


# ---------------------------------------------------------------- the paper's G_s


def gs_coefficients(config: Config) -> dict[str, float]:
    """Coefficients A₁..A₄ of the quartic of G_s (Eq. 14).

    A₄ = c_s/m_s + α + 2/T, A₃ = k_s/m_s + 2(c_s/m_s)/T + 1/T²,
    A₂ = 2(k_s/m_s)/T + (c_s/m_s)/T², A₁ = (k_s/m_s)/T² (units 1/s^(5-i)).

    Examples
    --------
    >>> from scanvib.analysis.stability import gs_coefficients
    >>> from scanvib.config.params import Config
    >>> a = gs_coefficients(Config())  # Table 2 with α = 60 1/s, T = 0.1 s
    >>> round(a["A1"]), round(a["A4"], 2)
    (251800, 81.88)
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
    """Poles of G_s: roots of s⁴ + A₄s³ + A₃s² + A₂s + A₁ (Eq. 14), in rad/s.

    Examples
    --------
    >>> from scanvib.analysis.stability import gs_poles
    >>> from scanvib.config.params import Config
    >>> gs_poles(Config()).round(3)
    array([-45.107 +0.j   , -14.836-23.792j, -14.836+23.792j,  -7.101 +0.j   ])
    """
    a = gs_coefficients(config)
    roots = np.roots([1.0, a["A4"], a["A3"], a["A2"], a["A1"]]).astype(complex)
    return roots[np.lexsort((roots.imag, roots.real))]


def gs_response(config: Config, omega: np.ndarray) -> np.ndarray:
    """G_s(jω) = (Ts+1)² / (T²(s⁴ + A₄s³ + A₃s² + A₂s + A₁)) (Eq. 13), in s².

    Examples
    --------
    At ω = 0, G_s = 1/(k_s/m_s):

    >>> import numpy as np
    >>> from scanvib.analysis.stability import gs_response
    >>> from scanvib.config.params import Config
    >>> bool(np.isclose(gs_response(Config(), np.array([0.0]))[0], 1.0 / 2518.0))
    True
    """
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

    Examples
    --------
    >>> from scanvib.analysis.stability import routh_hurwitz_quartic
    >>> routh_hurwitz_quartic(1.0, 4.0, 6.0, 4.0).to_dict()["holds"]  # (s + 1)⁴
    True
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

    Examples
    --------
    (s + 1)⁴ = s⁴ + 4s³ + 6s² + 4s + 1 passes; s⁴ + s³ + s² + s + 1 has roots on
    the imaginary axis, exactly (A₄A₃ − A₂ = 0):

    >>> from scanvib.analysis.stability import routh_hurwitz_quartic
    >>> routh_hurwitz_quartic(1.0, 4.0, 6.0, 4.0).holds
    True
    >>> routh_hurwitz_quartic(1.0, 1.0, 1.0, 1.0).conditions["A4*A3 - A2 > 0"]
    0.0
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
    """Routh-Hurwitz verdict for the quartic of G_s of this design.

    Examples
    --------
    >>> from scanvib.analysis.stability import gs_routh
    >>> from scanvib.config.params import Config
    >>> gs_routh(Config()).holds
    True
    """
    a = gs_coefficients(config)
    return routh_hurwitz_quartic(a["A1"], a["A2"], a["A3"], a["A4"])


def companion_matrix(A1: float, A2: float, A3: float, A4: float) -> np.ndarray:
    """A_z of Eq. (16): the companion matrix of Eq. (14) (docs/model.md, section 7).

    Ones on the superdiagonal, last row [−A₁, −A₂, −A₃, −A₄]; its
    characteristic polynomial is the quartic of Eq. (14).

    Examples
    --------
    >>> from scanvib.analysis.stability import companion_matrix
    >>> companion_matrix(1.0, 2.0, 3.0, 4.0)[3]
    array([-1., -2., -3., -4.])
    """
    Az = np.zeros((4, 4))
    Az[0, 1] = Az[1, 2] = Az[2, 3] = 1.0
    Az[3] = [-A1, -A2, -A3, -A4]  # Eq. (16)
    return Az


def a_z(config: Config) -> np.ndarray:
    """A_z (Eq. 16) of this design.

    Examples
    --------
    >>> import numpy as np
    >>> from scanvib.analysis.stability import a_z, gs_poles
    >>> from scanvib.config.params import Config
    >>> ev = np.linalg.eigvals(a_z(Config()))
    >>> bool(np.allclose(np.sort_complex(ev), np.sort_complex(gs_poles(Config()))))
    True
    """
    a = gs_coefficients(config)
    return companion_matrix(a["A1"], a["A2"], a["A3"], a["A4"])


def is_hurwitz(M: np.ndarray) -> bool:
    """True iff every eigenvalue of the square matrix M has a negative real part.

    Examples
    --------
    >>> import numpy as np
    >>> from scanvib.analysis.stability import is_hurwitz
    >>> is_hurwitz(np.array([[-1.0, 5.0], [0.0, -2.0]])), is_hurwitz(np.eye(2))
    (True, False)
    """
    return bool(np.max(np.linalg.eigvals(M).real) < 0.0)


def error_dynamics(config: Config) -> tuple[np.ndarray, np.ndarray]:
    """A_β and B_β of Eq. (21), for x_β = diag(1, 1/β)[x̃̇_t, x̃̈_t]ᵀ.

    Derived (Appendix B, signs rebuilt): with Eq. (17) substituted,
    ẋ_β = (A_β + βB_β) x_β + β⁻¹C z + β⁻¹D V_td with

        A_β = [[0, 0], [−c_t/m_t, α − c_t/m_t]],   B_β = [[0, 1], [−1, −3]]

    (A_β in 1/s; B_β dimensionless). See :mod:`scanvib.analysis.theorem1` for C, D.

    Examples
    --------
    >>> from scanvib.analysis.stability import error_dynamics
    >>> from scanvib.config.params import Config
    >>> A_beta, B_beta = error_dynamics(Config())
    >>> A_beta[1].round(2).tolist(), B_beta.tolist()
    ([-0.55, 59.45], [[0.0, 1.0], [-1.0, -3.0]])
    """
    ct, alpha = config.plant.ct_mt, config.controller.alpha
    A_beta = np.array([[0.0, 0.0], [-ct, alpha - ct]])  # Eq. (21)
    B_beta = np.array([[0.0, 1.0], [-1.0, -3.0]])  # Eq. (21)
    return A_beta, B_beta


# ---------------------------------------------------------------- frequency responses


def loop_gain(config: Config, omega: np.ndarray) -> np.ndarray:
    """L(jω) of the loop broken at u, with 1 + L = 0 on the closed-loop poles.

    Examples
    --------
    At ω = 0 the loop gain is β/(c_t/m_t):

    >>> import numpy as np
    >>> from scanvib.analysis.stability import loop_gain
    >>> from scanvib.config.params import Config
    >>> round(float(loop_gain(Config(), np.array([0.0]))[0].real), 4), round(160.0 / 0.55, 4)
    (290.9091, 290.9091)
    """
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

    Examples
    --------
    At ω = 1/T the estimate is half the ideal differentiator (6 dB low):

    >>> import numpy as np
    >>> from scanvib.analysis.stability import estimator_response
    >>> from scanvib.config.params import Config
    >>> est, ideal = estimator_response(Config(), np.array([10.0]))  # T = 0.1 s
    >>> round(float(abs(est[0] / ideal[0])), 6)
    0.5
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

    Examples
    --------
    At the head mode √(k_s/m_s) the control removes the resonance peak:

    >>> import numpy as np
    >>> from scanvib.analysis.stability import disturbance_response
    >>> from scanvib.config.params import Config
    >>> passive, closed = disturbance_response(Config(), np.array([np.sqrt(2518.0)]))
    >>> bool(abs(passive[0]) > 20.0 > 1.0 > abs(closed[0]))
    True
    """
    passive = closed_loop_model(config.with_values("controller", kind="passive"))
    closed = closed_loop_model(config.with_values("controller", kind="paper"))
    return (
        passive.frequency_response(omega, "rel_acc", "disturbance"),
        closed.frequency_response(omega, "rel_acc", "disturbance"),
    )

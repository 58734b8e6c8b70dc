"""Stability margins of the loop broken at the motor input, found with python-control.

:func:`stability_margins` builds on ``control.stability_margins`` of
python-control, whose polynomial method finds every crossing of the loop gain
L(jω) on the whole frequency axis, also those between the points of a
frequency grid (:func:`control_candidates`); each crossing is then polished
with Brent's method on the state-space L(jω) of
:func:`scanvib.model.linear.loop_gain_model`. The sign changes on a
logarithmic grid are kept beside them, a fallback where python-control cannot
compute its polynomials.

Measured on 400 random designs (α 0.1-3000 1/s, T 1e-4-3 s, β 1-1e4 1/s and
plant ratios over several decades): the grid search alone missed crossings
in 12 of them, 4 of those unstable designs it reported with an infinite gain
margin and a positive phase margin; with python-control's candidates none is
missed, the residuals stay at the floating-point floor (|L| − 1 and
Im L/|L| ≤ 5e-10 where |L| changes by 2e4 per relative unit of ω), and the
modulus margin is the true minimum between grid points (it was up to 88 %
too large). ``import control`` takes 3.5-4 s here (it loads SciPy's signal
package and ``matplotlib.pyplot``), so this module imports it only when a
margin is asked for; ``scanvib analyze`` takes about 2.9 s longer for it.

Units: frequencies in rad/s, phases in degrees, gains as plain ratios.

Examples
--------
>>> from scanvib.analysis.margins import stability_margins
>>> from scanvib.config.params import Config
>>> m = stability_margins(Config())
>>> m.gain_margin, round(m.phase_margin, 2)
(inf, 91.84)
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from scanvib.config.params import Config
from scanvib.model.linear import StateSpaceModel, loop_gain_model, transfer

__all__ = ["DEFAULT_OMEGA", "Margins", "control_candidates", "stability_margins"]


def _brentq() -> Any:
    """SciPy's Brent root finder, imported when first needed (``scipy.optimize`` costs
    about 0.5 s of start-up, which every command importing this module would pay)."""
    from scipy.optimize import brentq

    return brentq


#: Default frequency grid of the margin search (and of the responses), in rad/s.
DEFAULT_OMEGA = np.logspace(-2, 5, 4001)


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
        min of |1 + L(jω)| over the grid and python-control's stationary points
        of it in the search range: the distance of the Nyquist curve from −1.
    modulus_frequency : float
        The frequency where that minimum occurs, in rad/s (the top of the
        grid if the distance is still shrinking there, as when L → 0).
    all_phase_crossovers, all_gain_crossovers : tuple of float
        Every crossing found in the search range, in rad/s, ascending.

    Examples
    --------
    >>> from scanvib.analysis.margins import stability_margins
    >>> from scanvib.config.params import Config
    >>> m = stability_margins(Config())
    >>> round(m.delay_margin * 1e3, 2)  # ms of extra loop delay the design tolerates
    5.29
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


#: Relative half-widths of the brackets in which a python-control crossing is polished.
_POLISH_BRACKETS = (1e-9, 1e-6)
#: Crossings closer than this (relative) are one crossing.
_SAME_CROSSING = 1e-8
#: |f| below which an unbracketed python-control candidate still counts as a crossing.
_TANGENT = 1e-7


def _crossings(f: Any, omega: np.ndarray, values: np.ndarray) -> list[float]:
    """Refined roots of f(ω) between grid points where ``values`` changes sign."""
    roots = []
    for i in np.nonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0)[0]:
        roots.append(float(_brentq()(f, omega[i], omega[i + 1], xtol=1e-14, rtol=1e-13)))
    return roots


def _polish(f: Any, w0: float, lo: float, hi: float) -> float | None:
    """A root of f near the candidate w0 (rad/s), refined with Brent's method.

    None if f has no sign change in the brackets around w0 and |f(w0)| is not
    below :data:`_TANGENT` (the candidate was not a crossing of this f).
    """
    for rel in _POLISH_BRACKETS:
        a, b = max(lo, w0 * (1.0 - rel)), min(hi, w0 * (1.0 + rel))
        fa, fb = f(a), f(b)
        if fa == 0.0:
            return float(a)
        if fa * fb < 0.0:
            return float(_brentq()(f, a, b, xtol=1e-14, rtol=1e-13))
    return float(w0) if abs(f(w0)) <= _TANGENT else None


def _merge(found: list[float], extra: list[float]) -> list[float]:
    """``found`` and the roots of ``extra`` that are not already in it, ascending."""
    out = list(found)
    for w in extra:
        if all(abs(w - v) > _SAME_CROSSING * max(abs(v), 1e-300) for v in out):
            out.append(w)
    return sorted(out)


def control_candidates(m: StateSpaceModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """python-control's crossing frequencies of a loop gain, by its polynomial method.

    ``control.stability_margins(..., returnall=True)`` finds the frequencies
    on the whole axis from the polynomials of L(jω): every phase crossover
    (on the negative real axis), gain crossover and stationary point of
    |1 + L(jω)|, including those a frequency grid steps over (a lightly
    damped mode turns the phase through −180° and back in a band narrower
    than a grid step). Their accuracy is that of polynomial roots (|L| − 1
    and Im L/|L| up to 1e-8 on 400 random designs); :func:`stability_margins`
    polishes them on the state-space L(jω).

    Returns
    -------
    phase, gain, stationary : numpy.ndarray
        The finite, positive frequencies, in rad/s (empty where python-control
        cannot compute them, e.g. for coefficients beyond floating point).

    Examples
    --------
    >>> from scanvib.analysis.margins import control_candidates
    >>> from scanvib.config.params import Config
    >>> from scanvib.model.linear import loop_gain_model
    >>> phase, gain, _ = control_candidates(loop_gain_model(Config()))
    >>> phase.size, gain.round(1)
    (0, array([302.8]))
    """
    import control

    from scanvib.analysis.interop import as_statespace

    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            _, _, _, wpc, wgc, wms = control.stability_margins(as_statespace(m), returnall=True)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError):
        wpc = wgc = wms = np.zeros(0)

    def clean(w: Any) -> np.ndarray:
        w = np.real(np.asarray(w, dtype=complex).ravel())
        return np.sort(w[np.isfinite(w) & (w > 0.0)])

    return clean(wpc), clean(wgc), clean(wms)


def stability_margins(config: Config, omega: np.ndarray | None = None) -> Margins:
    """Gain, phase and modulus margins of the loop broken at u.

    The search range is that of ``omega`` (rad/s; default 10⁻² to 10⁵ rad/s).
    Crossings come from two sources, each refined with Brent's method on the
    state-space L(jω): python-control's polynomial method
    (:func:`control_candidates`), which also finds crossings between grid
    points, and the sign changes on the grid, a fallback where python-control
    cannot compute them. The gain crossover solves |L(jω)| = 1, the phase
    crossover Im L(jω) = 0 with Re L < 0. Of several crossings the one nearest
    to instability is reported (as python-control does: smallest |log GM| and
    smallest |PM|). The phase margin follows python-control's sign convention,
    so a loop with several gain crossovers can be stable with a negative value
    there; the pole verdict (:func:`scanvib.analysis.stability.is_stable`) is
    the exact answer. The modulus margin is the smallest |1 + L| over the grid
    and python-control's stationary points in the range.

    Examples
    --------
    The paper's design: the phase never reaches −180°, so the gain margin is
    infinite; the phase margin is in degrees, the crossover in rad/s:

    >>> from scanvib.analysis.margins import stability_margins
    >>> from scanvib.config.params import Config
    >>> m = stability_margins(Config())
    >>> m.gain_margin, round(m.phase_margin, 2), round(m.gain_crossover, 1)
    (inf, 91.84, 302.8)
    """
    omega = DEFAULT_OMEGA if omega is None else np.asarray(omega, dtype=float)
    m = loop_gain_model(config)
    d = float(m.D[0, 0])
    lo, hi = float(np.min(omega)), float(np.max(omega))

    def gain_at(w: float) -> complex:
        return complex(transfer(m.A, m.B, m.C, d, np.array([w]))[0])

    def gain_f(w: float) -> float:
        return abs(gain_at(w)) - 1.0

    def phase_f(w: float) -> float:
        L = gain_at(w)
        return L.imag / abs(L) if L != 0.0 else 0.0

    Lw = transfer(m.A, m.B, m.C, d, omega)
    cand_pc, cand_gc, cand_ms = (c[(c >= lo) & (c <= hi)] for c in control_candidates(m))
    polished_gc = [_polish(gain_f, float(w), lo, hi) for w in cand_gc]
    polished_pc = [_polish(phase_f, float(w), lo, hi) for w in cand_pc]
    wgc = _merge(
        _crossings(gain_f, omega, np.abs(Lw) - 1.0), [w for w in polished_gc if w is not None]
    )
    wpc = _merge(
        _crossings(lambda w: gain_at(w).imag, omega, Lw.imag),
        [w for w in polished_pc if w is not None],
    )
    wpc = [w for w in wpc if gain_at(w).real < 0.0]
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
    distance = np.abs(1.0 + Lw)
    k = int(np.argmin(distance))
    modulus, w_mod = float(distance[k]), float(omega[k])
    for w in cand_ms:
        dist = abs(1.0 + gain_at(float(w)))
        if dist < modulus:
            modulus, w_mod = dist, float(w)
    return Margins(
        gain_margin=gm,
        phase_crossover=w_pc,
        phase_margin=pm,
        gain_crossover=w_gc,
        modulus_margin=modulus,
        modulus_frequency=w_mod,
        all_phase_crossovers=tuple(wpc),
        all_gain_crossovers=tuple(wgc),
    )

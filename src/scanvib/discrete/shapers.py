"""Input shapers for one damped mode: design, application and robustness (pure maths).

A shaper is a train of impulses with amplitudes A_i > 0, ΣA_i = 1, at times
0 = t_1 < … < t_N (s). Convolving a command with it leaves the command's final
value unchanged and delays it by at most t_N. For a mode
ẍ + 2ζωẋ + ω²x = u (ω = 2πf, ω_d = ω√(1-ζ²)) the *residual vibration* left after
the train, relative to one unit impulse applied at t_N, is (Singer & Seering 1990)

    V(ω, ζ) = e^{-ζωt_N} √(C² + S²),   C + jS = Σ A_i e^{ζωt_i} e^{jω_d t_i},

computed here as |Σ A_i e^{(ζω + jω_d)(t_i - t_N)}|, the same number without overflow.

Designs, with K = e^{-ζπ/√(1-ζ²)} and the damped period T_d = 1/(f√(1-ζ²)):

=========== =============================================== ============================
shaper      amplitudes (before normalising to sum 1)         times / T_d
=========== =============================================== ============================
ZV          1, K                                             0, 1/2
ZVD         1, 2K, K²                                        0, 1/2, 1
MZV         1, √2 K', K'² with K' = K^{3/4}                  0, 3/8, 3/4
EI          solved (see below); ζ = 0: (1+V)/4, (1-V)/2, …   ζ = 0: 0, 1/2, 1
2-hump EI   solved (see below); ζ = 0: a, 1/2-a, 1/2-a, a    ζ = 0: 0, 1/2, 1, 3/2
=========== =============================================== ============================

ZV and ZVD are Singer & Seering (1990): V(ω_n) = 0, and for ZVD also ∂V/∂ω = 0
(the residual polynomial Σ A_k w^{N-k} in w = e^{-(ζ+j√(1-ζ²))ωT_d/2} has a double
root at w = -K). MZV, as documented for Klipper, puts three impulses at phases 0,
3π/4, 3π/2 of the damped oscillation; their damping-compensated weights
A_i e^{ζωt_i} must close a vector triangle, which gives 1 : √2 : 1.

EI and 2-hump EI (Singhose, Seering & Singer 1994; Singhose, Porter, Tuttle &
Singer 1997) are defined by their conditions, which this module solves exactly
(Newton, ``scipy.optimize.fsolve``) in normalised units (f_n = 1, r = f/f_n):

* EI, 3 impulses: V(1) = V_tol, ∂V/∂r(1) = 0 (the hump sits at the design
  frequency) and V = 0 (C = S = 0) at one r < 1 and one r > 1;
* 2-hump EI, 4 impulses: V(1) = 0 (C = S = 0), V = V_tol with ∂V/∂r = 0 at one
  hump either side, and V = 0 at one r beyond each hump.

At ζ = 0 the solutions are the published closed forms (above, with
a = (3X² + 2X + 3V²)/(16X), X = (V²(√(1-V²) + 1))^{1/3}); for ζ > 0 they are
continued in ζ from there. Singhose's damped EI tables are surface fits to
numerical optima and differ from these exact solutions by < 0.1 % at ζ = 0.02.
The solution branch ends where impulses would merge or turn negative (for V_tol =
0.05 near ζ ≈ 0.69 for EI and ζ ≈ 0.45 for 2-hump EI); beyond it the design raises
:class:`~scanvib.errors.ParameterError`.
"""

from __future__ import annotations

import functools
import math
import warnings
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from scanvib.errors import ParameterError

SHAPER_NAMES = ("zv", "zvd", "mzv", "ei", "two_hump_ei")
_ALIASES = {"2hump_ei": "two_hump_ei", "2-hump-ei": "two_hump_ei", "2hei": "two_hump_ei"}
_SNAP = 1e-9  # impulse positions within this many samples of a grid point are on it


@dataclass(frozen=True, eq=False)
class Shaper:
    """A train of impulses ``amplitudes`` (1) at ``times`` (s, first 0, non-decreasing).

    Examples
    --------
    >>> s = zvd(8.0, 0.02)
    >>> round(s.duration, 6)
    0.125025
    """

    name: str
    amplitudes: np.ndarray
    times: np.ndarray

    def __post_init__(self) -> None:
        a = np.array(self.amplitudes, dtype=float).ravel()
        t = np.array(self.times, dtype=float).ravel()
        if a.size == 0 or a.size != t.size:
            raise ParameterError(
                f"shaper {self.name!r} has {a.size} amplitudes and {t.size} times; "
                "allowed: equal, non-zero counts"
            )
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(t))):
            raise ParameterError(f"shaper {self.name!r} is not finite; allowed: finite values")
        if t[0] != 0.0 or np.any(np.diff(t) < 0.0):
            raise ParameterError(
                f"shaper {self.name!r} times start at {float(t[0])!r} s or decrease; "
                "allowed: 0 = t_1 <= t_2 <= ... (s)"
            )
        a.setflags(write=False)
        t.setflags(write=False)
        object.__setattr__(self, "amplitudes", a)
        object.__setattr__(self, "times", t)

    @property
    def duration(self) -> float:
        """The added delay t_N (s): the last impulse time."""
        return float(self.times[-1])

    @property
    def centroid(self) -> float:
        """The mean (group) delay Σ A_i t_i / Σ A_i (s)."""
        return float(np.dot(self.amplitudes, self.times) / self.amplitudes.sum())

    def apply(self, signal: np.ndarray, dt: float, initial: float | None = None) -> np.ndarray:
        """Convolve a uniformly sampled signal with the impulse train.

        y[n] = Σ_i A_i x(nΔt - t_i), with x(t) evaluated by linear interpolation between
        samples: each impulse at p = t_i/Δt samples is split into A_i(1 - φ) at lag ⌊p⌋
        and A_i φ at lag ⌊p⌋ + 1, φ = p - ⌊p⌋. Rounding to the nearest sample would shift
        each impulse by up to Δt/2; the split keeps its delay exact in the mean (first
        moment) and makes shaping exact for piecewise-linear commands. Before the first
        sample the signal is taken as ``initial`` (default ``signal[0]``: at rest there);
        a speed command that steps up at t = 0 from standstill passes ``initial=0``.
        Impulses within 1e-9 samples of a grid point are put on it (no 1e-17 slivers).

        Parameters
        ----------
        signal : np.ndarray
            1-D samples x[n] at t = nΔt (any unit, e.g. m/s for a speed command).
        dt : float
            Sample interval Δt (s), > 0.
        initial : float, optional
            Value of the signal before its first sample.

        Returns
        -------
        np.ndarray
            y, same length. With ΣA_i = 1, a step reaches its final value at the first
            sample at or after t_N, and the area Σ y Δt of a pulse that ends before
            ``len - t_N/Δt`` equals that of x.
        """
        x = np.asarray(signal, dtype=float)
        if x.ndim != 1:
            raise ParameterError(f"signal has shape {x.shape}; allowed: a 1-D array")
        lags, weights = self.taps(dt)
        y = np.zeros_like(x)
        before = x[0] if initial is None else float(initial)
        for lag, w in zip(lags, weights, strict=True):
            if lag == 0:
                y += w * x
            elif lag < x.size:
                y[lag:] += w * x[:-lag]
                y[:lag] += w * before
            else:
                y += w * before if x.size else 0.0
        return y

    def taps(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The shaper as an FIR filter at sample interval ``dt``: (lags, weights).

        Each impulse is split between the two samples around it, as
        :meth:`apply` describes; only the non-zero taps are returned, in
        ascending lag (int64, samples), so y[n] = Σ_i w_i x[n - lag_i].

        Examples
        --------
        >>> zv = Shaper("zv", np.array([0.5, 0.5]), np.array([0.0, 0.0025]))
        >>> lags, weights = zv.taps(0.001)
        >>> lags.tolist(), weights.tolist()
        ([0, 2, 3], [0.5, 0.25, 0.25])
        """
        dt = _real("dt", dt, "s")
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ParameterError(f"dt = {dt!r} s is out of range; allowed: finite dt > 0 s")
        p = self.times / dt
        near = np.rint(p)
        p = np.where(np.abs(p - near) <= _SNAP, near, p)
        lo = np.floor(p)
        hi_w = self.amplitudes * (p - lo)
        lags = np.concatenate((lo, lo + 1.0)).astype(np.int64)
        kernel = np.bincount(lags, weights=np.concatenate((self.amplitudes - hi_w, hi_w)))
        nonzero = np.flatnonzero(kernel)
        return nonzero.astype(np.int64), kernel[nonzero]


class ShaperDelay(NamedTuple):
    """Delay measures of a shaper, all in s."""

    duration: float  #: added delay t_N: the command is finished t_N later
    centroid: float  #: mean delay Σ A_i t_i (the shift of a ramp, or of a pulse's centroid)
    spread: float  #: RMS width √(Σ A_i (t_i - centroid)²): how much the command is smoothed


def _real(name: str, value: object, unit: str) -> float:
    try:
        return float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ParameterError(
            f"{name} = {value!r} is invalid; allowed: a real number ({unit})"
        ) from None


def _check(f: float, zeta: float, *, f_min_open: bool = True) -> tuple[float, float]:
    f, zeta = _real("f", f, "Hz"), _real("zeta", zeta, "1")
    if not (math.isfinite(f) and (f > 0.0 if f_min_open else f >= 0.0)):
        allowed = "finite f > 0 Hz" if f_min_open else "finite f >= 0 Hz"
        raise ParameterError(f"f = {f!r} Hz is out of range; allowed: {allowed}")
    if not 0.0 <= zeta < 1.0:
        raise ParameterError(f"zeta = {zeta!r} is out of range; allowed: 0 <= zeta < 1")
    return f, zeta


def _check_vtol(vtol: float) -> float:
    vtol = _real("vtol", vtol, "1")
    if not 0.0 < vtol < 1.0:
        raise ParameterError(f"vtol = {vtol!r} is out of range; allowed: 0 < vtol < 1")
    return vtol


def _make(name: str, weights: list[float], times_over_td: list[float], f: float, zeta: float):
    a = np.asarray(weights, dtype=float)
    t_d = 1.0 / (f * math.sqrt(1.0 - zeta * zeta))
    return Shaper(name, a / math.fsum(a), np.asarray(times_over_td, dtype=float) * t_d)


def zv(f: float, zeta: float) -> Shaper:
    """Zero-vibration shaper (Singer & Seering 1990): A ∝ [1, K], t = [0, T_d/2].

    Parameters
    ----------
    f : float
        Natural frequency f_n of the mode (Hz), > 0.
    zeta : float
        Damping ratio ζ, 0 <= ζ < 1.

    Returns
    -------
    Shaper
        Amplitudes normalised to ΣA_i = 1, times in s (T_d = 1/(f√(1-ζ²)) s).
    """
    f, zeta = _check(f, zeta)
    k = math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta * zeta))
    return _make("zv", [1.0, k], [0.0, 0.5], f, zeta)


def zvd(f: float, zeta: float) -> Shaper:
    """ZV-and-derivative shaper (Singer & Seering 1990): A ∝ [1, 2K, K²], t = [0, ½, 1]·T_d.

    Parameters and result as for :func:`zv`; also ∂V/∂f = 0 at the design point.
    """
    f, zeta = _check(f, zeta)
    k = math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta * zeta))
    return _make("zvd", [1.0, 2.0 * k, k * k], [0.0, 0.5, 1.0], f, zeta)


def mzv(f: float, zeta: float) -> Shaper:
    """MZV shaper: A ∝ [1, √2 K', K'²], K' = e^{-¾ζπ/√(1-ζ²)}, t = [0, ⅜, ¾]·T_d.

    Parameters and result as for :func:`zv`: shorter than ZVD (¾ T_d), less robust.
    """
    f, zeta = _check(f, zeta)
    k = math.exp(-0.75 * zeta * math.pi / math.sqrt(1.0 - zeta * zeta))
    return _make("mzv", [1.0, math.sqrt(2.0) * k, k * k], [0.0, 0.375, 0.75], f, zeta)


def _response(a: np.ndarray, t: np.ndarray, omega: np.ndarray, zeta: float):
    """R(ω) = Σ A_i e^{s(t_i - t_N)} with s = ω(ζ + j√(1-ζ²)), and dR/dω; V = |R|."""
    s = zeta + 1j * math.sqrt(1.0 - zeta * zeta)
    e = np.exp(np.multiply.outer(np.asarray(omega, dtype=float), s * (t - t[-1])))
    return e @ a, s * (e @ (a * (t - t[-1])))


def _unpack(x: np.ndarray, n: int):
    a = np.append(x[: n - 1], 1.0 - x[: n - 1].sum())
    return a, np.concatenate(([0.0], x[n - 1 : 2 * n - 2])), x[2 * n - 2 :]


def _ei_equations(x: np.ndarray, zeta: float, vtol: float, n: int) -> np.ndarray:
    a, t, r = _unpack(x, n)
    big_r, d = _response(a, t, 2.0 * math.pi * np.concatenate(([1.0], r)), zeta)
    hump = [0] if n == 3 else [1, 2]  # where V = vtol and dV/dr = 0
    zero = [1, 2] if n == 3 else [0, 3, 4]  # where C = S = 0
    eqs = [abs(big_r[i]) ** 2 - vtol * vtol for i in hump]
    eqs += [(np.conj(big_r[i]) * d[i]).real for i in hump]
    eqs += [v for i in zero for v in (big_r[i].real, big_r[i].imag)]
    return np.asarray(eqs)


def _ei_start(n: int, vtol: float) -> np.ndarray:
    """The undamped closed form, with its hump and zero frequency ratios."""
    if n == 3:
        r0 = math.acos(-(1.0 - vtol) / (1.0 + vtol)) / math.pi
        return np.array([(1.0 + vtol) / 4, (1.0 - vtol) / 2, 0.5, 1.0, r0, 2.0 - r0])
    v2 = vtol * vtol
    x = (v2 * (math.sqrt(1.0 - v2) + 1.0)) ** (1.0 / 3.0)
    a = (3.0 * x * x + 2.0 * x + 3.0 * v2) / (16.0 * x)
    ch, cz = math.sqrt((8 * a - 1) / (24 * a)), math.sqrt((8 * a - 1) / (8 * a))
    r = [2.0 * math.acos(c) / math.pi for c in (ch, -ch, cz, -cz)]
    return np.array([a, 0.5 - a, 0.5 - a, 0.5, 1.0, 1.5, *r])


def _valid(x: np.ndarray, n: int) -> bool:
    a, t, r = _unpack(x, n)
    lo, hi = (r[0], r[1]) if n == 3 else (r[2], r[3])
    inner = n == 3 or lo < r[0] < 1.0 < r[1] < hi
    return bool(np.all(a > 0) and np.all(np.diff(t) > 0) and 0 < lo < 1 < hi < 100 and inner)


@functools.lru_cache(maxsize=512)
def _ei_solution(n: int, zeta: float, vtol: float) -> tuple[np.ndarray, np.ndarray]:
    """Amplitudes and times (units of 1/f_n) of the n-impulse EI, continued from ζ = 0."""
    x, done, step = _ei_start(n, vtol), 0.0, 0.1
    while done < zeta:
        z = min(zeta, done + step)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            from scipy.optimize import fsolve  # lazy: scipy.optimize costs ~0.4 s of start-up

            y = fsolve(_ei_equations, x, args=(z, vtol, n), xtol=1e-14)
            good = _valid(y, n) and np.max(np.abs(_ei_equations(y, z, vtol, n))) < 1e-12
        if good:
            x, done, step = y, z, min(2.0 * step, 0.2)
        elif (step := step / 2.0) < 1e-3:
            raise ParameterError(
                f"zeta = {zeta!r} is out of range for {'ei' if n == 3 else 'two_hump_ei'} "
                f"with vtol = {vtol!r}; allowed: 0 <= zeta <= {done:.3g} (no positive solution)"
            )
    a, t, _ = _unpack(x, n)
    return a / math.fsum(a), t


def ei(f: float, zeta: float, vtol: float = 0.05) -> Shaper:
    """Extra-insensitive shaper: V = vtol with ∂V/∂f = 0 at f, V = 0 either side.

    Parameters
    ----------
    f, zeta : float
        Design natural frequency (Hz, > 0) and damping ratio (0 <= ζ < 1).
    vtol : float
        Vibration tolerance V_tol (fraction, 0 < V_tol < 1) left at the design point.

    Raises
    ------
    ParameterError
        Bad inputs, or ζ beyond the end of the solution branch for this vtol.
    """
    f, zeta = _check(f, zeta)
    a, t = _ei_solution(3, zeta, _check_vtol(vtol))
    return Shaper("ei", a, t / f)


def two_hump_ei(f: float, zeta: float, vtol: float = 0.05) -> Shaper:
    """Two-hump EI shaper: V = 0 at f, humps of height vtol either side (4 impulses).

    Parameters as for :func:`ei`; the duration is about 1.5 T_d.
    """
    f, zeta = _check(f, zeta)
    a, t = _ei_solution(4, zeta, _check_vtol(vtol))
    return Shaper("two_hump_ei", a, t / f)


def design(name: str, f: float, zeta: float, vtol: float = 0.05) -> Shaper:
    """Design the shaper called ``name`` (one of :data:`SHAPER_NAMES`) for (f Hz, ζ)."""
    key = str(name).strip().lower()
    key = _ALIASES.get(key, key)
    if key not in SHAPER_NAMES:
        raise ParameterError(f"shaper name {name!r} is invalid; allowed: {', '.join(SHAPER_NAMES)}")
    if key in ("ei", "two_hump_ei"):
        return ei(f, zeta, vtol) if key == "ei" else two_hump_ei(f, zeta, vtol)
    _check_vtol(vtol)
    return {"zv": zv, "zvd": zvd, "mzv": mzv}[key](f, zeta)


def residual_vibration(shaper: Shaper, f: float, zeta: float) -> float:
    """Residual vibration V (fraction) of a mode at (f Hz, ζ) after the shaper.

    V = e^{-ζωt_N}√(C² + S²), C = ΣA_i e^{ζωt_i}cos(ω_d t_i), S = ΣA_i e^{ζωt_i}sin(ω_d t_i),
    ω = 2πf, ω_d = ω√(1-ζ²): the amplitude of the mode's free vibration after t_N
    relative to that of a unit impulse at t_N. f = 0 gives ΣA_i (1 for a unit-sum shaper).
    """
    f, zeta = _check(f, zeta, f_min_open=False)
    big_r, _ = _response(shaper.amplitudes, shaper.times, np.array([2.0 * math.pi * f]), zeta)
    return float(abs(big_r[0]))


def sensitivity(
    shaper: Shaper, f_design: float, zeta: float, ratios: np.ndarray | list[float]
) -> np.ndarray:
    """Residual vibration V(r·f_design, ζ) against the frequency ratio r = f/f_design.

    Parameters
    ----------
    shaper : Shaper
    f_design : float
        Frequency (Hz, > 0) the ratios refer to, normally the design frequency.
    zeta : float
        Damping ratio of the actual mode, 0 <= ζ < 1.
    ratios : array_like
        Finite ratios r >= 0.

    Returns
    -------
    np.ndarray
        V for each ratio, same shape; V → ΣA_i = 1 as r → 0.
    """
    f_design, zeta = _check(f_design, zeta)
    r = np.asarray(ratios, dtype=float)
    if not (np.all(np.isfinite(r)) and np.all(r >= 0.0)):
        raise ParameterError("ratios contain negative or non-finite values; allowed: finite r >= 0")
    omega = 2.0 * math.pi * f_design * r.ravel()
    big_r, _ = _response(shaper.amplitudes, shaper.times, omega, zeta)
    return np.abs(big_r).reshape(r.shape)


def smoothing(shaper: Shaper) -> ShaperDelay:
    """Added delay t_N, centroid delay ΣA_i t_i and RMS spread of the shaper (s)."""
    a = shaper.amplitudes / shaper.amplitudes.sum()
    c = float(np.dot(a, shaper.times))
    spread = math.sqrt(max(float(np.dot(a, (shaper.times - c) ** 2)), 0.0))
    return ShaperDelay(shaper.duration, c, spread)

"""Stage 3 of the identification: the head's spring mode and dead zone from ring-downs.

Wherever the head slides (|g| > d), its own acceleration f (the head
accelerometer) obeys, by Eqs. (2)-(3),

    f̈ + (c_s/m_s) ḟ + (k_s/m_s) f = (k_s/m_s) ẍ_t + (c_s/m_s) x⃛_t,

whatever d is, because f = g ∓ d there. A *lobe* is an interval where the
measured |f| is clearly above the noise, so the head surely slides.

* :func:`fit_ringdown`: the equation above, integrated twice over each lobe
  (the drive terms from the encoder), is linear in k_s/m_s and c_s/m_s with
  two free constants per lobe; least squares over all lobes.
* :func:`fit_lobes` then fits each lobe with rest (drive input constant) as a
  damped half sine f = ẍ_t + R e^{-στ} cos(ω_d τ - φ), σ = c_s/(2m_s). Between
  two lobes of opposite sign the head coasts through the band (f = 0) for
  a time T_dw; since g goes from ±d to ∓d, with the slope S = |ḟ| at the lobe
  edges, d = S·T_dw/2 at rest (:func:`dwell_deadzone`, which keeps the small
  drive terms). The peak amplitudes of a chain of consecutive lobes decay by
  e^{-σπ/ω_d} per lobe (the head is not damped inside the band), which gives
  c_s/m_s (:func:`decrement_damping`).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import signal

from scanvib.identify.base import Z95, Calibration, Estimate, IdentifyError, cumtrapz, lowpass, ols
from scanvib.identify.logs import Log


def welch_peak(logs: list[Log], calibrations: list[Calibration],
               band: tuple[float, float] = (1.0, math.inf)) -> dict[str, Any]:  # fmt: skip
    """Stage 2: the spring mode from the Welch PSD of the relative acceleration.

    Returns the peak frequency f_p (Hz; parabolic interpolation of the log
    PSD), k_s/m_s ≈ (2π f_p)², c_s/m_s ≈ 2π × half-power width (an upper
    bound when the width is near the resolution), the resolution and the
    spectrum itself (averaged over the logs, on the first log's grid).
    """
    spectra = []
    for log, cal in zip(logs, calibrations, strict=True):
        rel = cal.head(log) - cal.drive(log)
        nper = min(log.n, int(2 ** math.floor(math.log2(8.0 * log.rate))))  # ~ 8 s segments
        f, p = signal.welch(rel - rel.mean(), fs=log.rate, nperseg=nper, detrend="linear")
        spectra.append((f, p))
    f = spectra[0][0]
    psd = np.mean([np.interp(f, fi, pi) for fi, pi in spectra], axis=0)
    lo, hi = max(band[0], 2 * f[1]), min(band[1], f[-1] * 0.9)
    idx = np.flatnonzero((f >= lo) & (f <= hi))
    if idx.size < 3:
        raise IdentifyError("the logs are too short for a spectrum of the head mode")
    i = int(idx[np.argmax(psd[idx])])
    y0, y1, y2 = np.log(psd[i - 1 : i + 2])
    denom = y0 - 2 * y1 + y2
    shift = 0.5 * (y0 - y2) / denom if denom < 0 else 0.0
    df = float(f[1] - f[0])
    fp = float(f[i] + shift * df)
    half = psd[i] / 2.0
    left, right = i, i
    while left > 0 and psd[left] > half:
        left -= 1
    while right < psd.size - 1 and psd[right] > half:
        right += 1
    width = float(max(f[right] - f[left], df))
    w = 2.0 * math.pi * fp
    return {
        "f_peak_hz": fp, "resolution_hz": df, "half_power_width_hz": width,
        "ks_ms": Estimate(w * w, 2.0 * w * 2.0 * math.pi * df / 2.0, "Welch PSD peak"),
        "cs_ms": Estimate(2.0 * math.pi * width, 2.0 * math.pi * df, "Welch half-power width"),
        "f": f, "psd": psd,
    }  # fmt: skip


def lobes(f: np.ndarray, rate: float, f_mode: float, clipped: np.ndarray | None = None
          ) -> tuple[list[tuple[int, int]], float]:  # fmt: skip
    """Intervals [i, j) where the head surely slides: |f| well above the noise, one sign.

    ``f`` is the head acceleration (offset removed), smoothed below 3·f_mode
    for the test; each interval is shrunk by the smoother's spread and must
    span at least a fifth of a half period. Returns the intervals and the
    threshold used (m/s²).
    """
    cutoff = 3.0 * f_mode
    smooth = lowpass(f, cutoff, rate)
    high = f - smooth
    sigma_raw = 1.4826 * float(np.median(np.abs(high - np.median(high))))
    sigma = sigma_raw * math.sqrt(min(1.0, 2.0 * cutoff / rate))
    thr = max(8.0 * sigma, 1e-9)
    above = np.abs(smooth) > thr
    sign = np.sign(smooth)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], above.astype(np.int8), [0]])))
    shrink = max(1, round(0.15 * rate / cutoff))
    min_len = max(6, round(0.2 * rate / (2.0 * f_mode)))
    out = []
    for i, j in zip(edges[::2], edges[1::2], strict=True):
        # split where the sign changes inside (cannot happen above a threshold, but be safe)
        i, j = i + shrink, j - shrink
        if j - i < min_len or np.any(sign[i:j] != sign[i]):
            continue
        if clipped is not None and clipped[i:j].any():
            continue
        out.append((int(i), int(j)))
    return out, thr


def clipped_mask(x: np.ndarray) -> np.ndarray:
    """Samples at the extreme values of ``x`` when those repeat (a saturated sensor)."""
    mask = np.zeros(x.size, dtype=bool)
    for extreme in (x.max(), x.min()):
        at = x == extreme
        if at.sum() >= 3:
            mask |= at
    return mask


def fit_ringdown(logs: list[Log], calibrations: list[Calibration], f_mode: float) -> dict[str, Any]:
    """Stage 3: k_s/m_s and c_s/m_s from the free response of the head on its lobes.

    See the module docstring for the equation. Per lobe, the constant and
    slope are projected out; one common τ² term absorbs a residual offset of
    the head accelerometer. Returns the estimates, the lobe count and the
    fraction of samples used.
    """
    rows_y, rows_x, n_lobes, used, total = [], [], 0, 0, 0
    for log, cal in zip(logs, calibrations, strict=True):
        h = log.period
        f = cal.head(log)
        clip = clipped_mask(log.head_acc) | clipped_mask(log.drive_acc)
        intervals, _ = lobes(f, log.rate, f_mode, clip)
        total += log.n
        for i, j in intervals:
            fi = f[i:j]
            a1 = log.drive_vel[i:j] - log.drive_vel[i]
            F1, A2 = cumtrapz(fi, h), cumtrapz(a1, h)
            F2 = cumtrapz(F1, h)
            tau = h * np.arange(j - i)
            X = np.column_stack([F1 - a1, F2 - A2, tau * tau])
            basis = np.column_stack([np.ones_like(tau), tau])
            q, _ = np.linalg.qr(basis)
            rows_y.append(fi - q @ (q.T @ fi))
            rows_x.append(X - q @ (q.T @ X))
            n_lobes += 1
            used += j - i
    if n_lobes < 4:
        raise IdentifyError(
            f"the head rings down too little in the logs ({n_lobes} usable lobes); "
            "raise the test plan's --u-max or lower the sensor noise"
        )
    y, X = np.concatenate(rows_y), np.vstack(rows_x)
    beta, se, _ = ols(X, y)
    ks, cs = -float(beta[1]), -float(beta[0])
    method = "ring-down lobes, twice-integrated free response, least squares"
    return {
        "ks_ms": Estimate(ks, Z95 * float(se[1]), method),
        "cs_ms": Estimate(cs, Z95 * float(se[0]), method),
        "lobes": n_lobes, "fraction_used": used / total,
    }  # fmt: skip


@dataclass(frozen=True)
class Lobe:
    """One fitted lobe of the head acceleration (times in s from the log start)."""

    log: int
    i: int
    j: int
    sign: int
    amp: float
    t_peak: float
    t_start: float
    t_end: float
    slope_start: float
    slope_end: float


def fit_lobes(logs: list[Log], cals: list[Calibration], v: dict[str, float], f_mode: float
              ) -> list[Lobe]:  # fmt: skip
    """Fit every lobe during which the input is constant with a damped half sine."""
    ks, cs = v["ks_ms"], max(v["cs_ms"], 0.0)
    sigma = 0.5 * cs
    w = math.sqrt(max(ks - sigma * sigma, 1e-6 * ks))
    out = []
    for n, (log, cal) in enumerate(zip(logs, cals, strict=True)):
        f = cal.head(log)
        clip = clipped_mask(log.head_acc) | clipped_mask(log.drive_acc)
        intervals, _ = lobes(f, log.rate, f_mode, clip)
        u_prev = np.concatenate([[log.u[0]], log.u[:-1]])
        acc = v["bt_mt"] * u_prev - v["ct_mt"] * log.drive_vel  # drive acceleration, Eq. (1)
        for i, j in intervals:
            if i < 2 or np.ptp(u_prev[i - 1 : j + 1]) != 0.0:
                continue
            mid = 0.5 * (i + j - 1)
            tau = (np.arange(i, j) - mid) * log.period
            env = np.exp(-sigma * tau)
            X = np.column_stack([env * np.cos(w * tau), env * np.sin(w * tau)])
            coef, *_ = np.linalg.lstsq(X, f[i:j] - acc[i:j], rcond=None)
            R, phi = math.hypot(*coef), math.atan2(coef[1], coef[0])
            s = 1 if np.mean(f[i:j]) > 0 else -1
            base = phi + (0.0 if s > 0 else math.pi)
            tc = (base - 2.0 * math.pi * round(base / (2.0 * math.pi))) / w
            ts, te = tc - 0.5 * math.pi / w, tc + 0.5 * math.pi / w
            if ts > tau[0] + 0.5 * log.period or te < tau[-1] - 0.5 * log.period:
                continue  # the interval is not one half sine
            t0 = log.t[0] + mid * log.period
            out.append(Lobe(
                n, i, j, s, R * math.exp(-sigma * tc), t0 + tc, t0 + ts, t0 + te,
                R * w * math.exp(-sigma * ts), R * w * math.exp(-sigma * te),
            ))  # fmt: skip
    return out


def _pairs(found: list[Lobe], logs: list[Log], w: float) -> list[tuple[Lobe, Lobe]]:
    """Consecutive lobes of opposite sign, input constant between, a plausible dwell apart."""
    pairs = []
    for a, b in itertools.pairwise(found):
        if a.log != b.log or a.sign == b.sign:
            continue
        gap = b.t_start - a.t_end
        if not -0.2 * math.pi / w <= gap <= 3.0 * math.pi / w:
            continue
        u = logs[a.log].u
        if np.ptp(u[a.i - 1 : b.j + 1]) != 0.0:
            continue
        pairs.append((a, b))
    return pairs


def _robust_mean(x: np.ndarray) -> tuple[float, float, int]:
    med = float(np.median(x))
    mad = 1.4826 * float(np.median(np.abs(x - med))) or float(np.std(x)) or 1e-12
    keep = x[np.abs(x - med) <= 4.0 * mad]
    se = float(np.std(keep, ddof=1) / math.sqrt(keep.size)) if keep.size > 1 else math.nan
    return float(np.mean(keep)), se, int(keep.size)


def dwell_deadzone(found: list[Lobe], logs: list[Log], v: dict[str, float]) -> dict[str, Any]:
    """d from the coast through the band between consecutive lobes (module docstring).

    Per pair: d = (S·T_dw + s·(c a_e T_dw - k∫(ẋ_t - ẋ_t,e)dt - cΔẋ_t))/2 with S the
    mean edge slope, s the sign of the first lobe, a_e the drive acceleration
    at its end; the mean over pairs (outliers beyond 4 MAD dropped).
    """
    ks, cs = v["ks_ms"], v["cs_ms"]
    w = math.sqrt(ks)
    values = []
    for a, b in _pairs(found, logs, w):
        log = logs[a.log]
        T = b.t_start - a.t_end
        grid = np.linspace(a.t_end, b.t_start, 9) if T > 0 else np.array([a.t_end])
        vel = np.interp(grid, log.t, log.drive_vel)
        dv = vel - vel[0]
        integral = float(np.trapezoid(dv, grid)) if T > 0 else 0.0
        acc_e = v["bt_mt"] * float(np.interp(a.t_end, log.t, log.u)) - v["ct_mt"] * vel[0]
        slope = 0.5 * (a.slope_end + b.slope_start)
        drive = cs * acc_e * T - ks * integral - cs * float(dv[-1])
        values.append(0.5 * (slope * T + a.sign * drive))
    if len(values) < 3:
        raise IdentifyError(
            f"too few ring-down cycles at rest in the logs ({len(values)}) to measure the dead "
            "zone; add rests after the steps (scanvib testplan does)"
        )
    mean, se, n = _robust_mean(np.array(values))
    return {"d": Estimate(max(mean, 0.0), Z95 * se, "ring-down dwell times in the band"),
            "pairs": n}  # fmt: skip


def decrement_damping(found: list[Lobe], logs: list[Log], v: dict[str, float]) -> dict[str, Any]:
    """c_s/m_s from the lobe amplitudes of each chain: ln F_i = const - σ·i·π/ω_d.

    Weighted least squares (weights F², the amplitude error being about
    constant) with one intercept per chain; c_s/m_s = 2σ.
    """
    w = math.sqrt(v["ks_ms"])
    pairs = _pairs(found, logs, w)
    chains: list[list[Lobe]] = []
    for a, b in pairs:
        if chains and chains[-1][-1] is a:
            chains[-1].append(b)
        else:
            chains.append([a, b])
    chains = [c for c in chains if len(c) >= 3]
    if not chains:
        raise IdentifyError("no ring-down of three or more cycles at rest in the logs")
    rows, ys, ws = [], [], []
    for n, chain in enumerate(chains):
        for i, lobe in enumerate(chain):
            row = np.zeros(1 + len(chains))
            row[0] = -i * math.pi / w
            row[1 + n] = 1.0
            rows.append(row)
            ys.append(math.log(lobe.amp))
            ws.append(lobe.amp)
    sw = np.array(ws)
    beta, se, _ = ols(np.array(rows) * sw[:, None], np.array(ys) * sw)
    return {"cs_ms": Estimate(max(2.0 * float(beta[0]), 0.0), Z95 * 2.0 * float(se[0]),
                              "ring-down lobe decrement"),
            "chains": len(chains), "lobes": int(sum(len(c) for c in chains))}  # fmt: skip

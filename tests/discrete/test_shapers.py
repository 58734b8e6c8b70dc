"""Input shapers: design conditions, robustness curves, delay and application.

Reference numbers come from outside the module under test: a literal re-implementation of
the Singer & Seering residual formula, a simulation of the damped mode (exact matrix
exponential between impulses), a superposition of its analytic impulse responses, and the
undamped closed forms derived by hand (vector sums at ζ = 0).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import expm
from scipy.optimize import brentq, minimize_scalar

from scanvib.discrete import shapers
from scanvib.errors import ParameterError

EPS = np.finfo(float).eps
DESIGN_POINTS = [(8.0, 0.02), (0.5, 0.0), (37.0, 0.1), (100.0, 0.3)]
freqs = st.floats(0.5, 100.0)
zetas = st.floats(0.0, 0.3)


def v_ref(s: shapers.Shaper, f: float, zeta: float) -> float:
    """V = e^{-ζωt_N}√(C² + S²), written out term by term (Singer & Seering 1990)."""
    w = 2.0 * math.pi * f
    wd = w * math.sqrt(1.0 - zeta**2)
    c = sum(
        a * math.exp(zeta * w * t) * math.cos(wd * t)
        for a, t in zip(s.amplitudes, s.times, strict=True)
    )
    si = sum(
        a * math.exp(zeta * w * t) * math.sin(wd * t)
        for a, t in zip(s.amplitudes, s.times, strict=True)
    )
    return math.exp(-zeta * w * s.times[-1]) * math.hypot(c, si)


def cs_ref(s: shapers.Shaper, r: float, f0: float, zeta: float) -> complex:
    """e^{-ζωt_N}(C + jS) at f = r·f0: smooth in r, zero where V is zero."""
    w = 2.0 * math.pi * f0 * r
    wd = w * math.sqrt(1.0 - zeta**2)
    tn = s.times[-1]
    return sum(
        a * math.exp(zeta * w * (t - tn)) * complex(math.cos(wd * t), math.sin(wd * t))
        for a, t in zip(s.amplitudes, s.times, strict=True)
    )


def v_simulated(s: shapers.Shaper, f: float, zeta: float) -> float:
    """Simulate ẍ + 2ζωẋ + ω²x = Σ A_i δ(t - t_i); amplitude after t_N relative to one impulse.

    From a state (x, v) at t_N the free motion is e^{-ζωτ}[x cos ω_dτ + (v + ζωx)/ω_d sin ω_dτ];
    a unit impulse at t_N gives amplitude 1/ω_d, so the ratio is √((ω_d x)² + (v + ζωx)²).
    """
    w = 2.0 * math.pi * f
    wd = w * math.sqrt(1.0 - zeta**2)
    a_mat = np.array([[0.0, 1.0], [-(w**2), -2.0 * zeta * w]])
    state, t_prev = np.zeros(2), 0.0
    for a, t in zip(s.amplitudes, s.times, strict=True):
        state = expm(a_mat * (t - t_prev)) @ state
        state[1] += a
        t_prev = t
    x, v = state
    return math.hypot(wd * x, v + zeta * w * x)


def v_superposed(s: shapers.Shaper, f: float, zeta: float) -> float:
    """Superpose h(t - t_i) = e^{-ζω(t-t_i)} sin(ω_d(t-t_i))/ω_d; read the amplitude after t_N."""
    w = 2.0 * math.pi * f
    wd = w * math.sqrt(1.0 - zeta**2)
    tau = np.linspace(0.0, 2.0 * math.pi / wd, 4001)  # one damped period after t_N
    t = s.times[-1] + tau
    lag = t[:, None] - s.times[None, :]
    y = (np.exp(-zeta * w * lag) * np.sin(wd * lag) / wd) @ s.amplitudes
    return float(np.max(np.abs(y * np.exp(zeta * w * tau))) * wd)


@settings(max_examples=60)
@given(f=freqs, zeta=zetas, name=st.sampled_from(shapers.SHAPER_NAMES))
def test_amplitudes_positive_and_sum_to_one(f: float, zeta: float, name: str) -> None:
    s = shapers.design(name, f, zeta)
    assert np.all(s.amplitudes > 0.0)
    assert math.fsum(s.amplitudes) == pytest.approx(1.0, abs=4 * EPS)
    assert s.times[0] == 0.0 and np.all(np.diff(s.times) > 0.0)
    assert s.duration == s.times[-1]


@pytest.mark.parametrize("name", ["zv", "zvd", "mzv"])
@pytest.mark.parametrize(("f", "zeta"), DESIGN_POINTS)
def test_zero_residual_at_design(name: str, f: float, zeta: float) -> None:
    s = shapers.design(name, f, zeta)
    assert v_ref(s, f, zeta) < 1e-9
    assert v_simulated(s, f, zeta) < 1e-9
    assert v_superposed(s, f, zeta) < 1e-9
    # the checks can fail: the same shaper on a 10 % stiffer mode leaves vibration
    assert v_simulated(s, 1.1 * f, zeta) > 1e-3


@pytest.mark.parametrize(("f", "zeta"), DESIGN_POINTS)
def test_zvd_derivative_zero_at_design(f: float, zeta: float) -> None:
    """V has a double zero at the design point: both C and S have zero slope there."""
    h = 1e-5
    zvd, zv = shapers.zvd(f, zeta), shapers.zv(f, zeta)
    dv = (v_ref(zvd, f * (1 + h), zeta) - v_ref(zvd, f * (1 - h), zeta)) / (2 * h)
    assert abs(dv) < 1e-6
    slope = abs(cs_ref(zvd, 1 + h, f, zeta) - cs_ref(zvd, 1 - h, f, zeta)) / (2 * h)
    assert slope < 1e-6  # |dV/dr| from either side at a zero of C + jS
    # ZV's zero is simple: the same measure is O(1) (central differences of V alone miss it)
    assert abs(cs_ref(zv, 1 + h, f, zeta) - cs_ref(zv, 1 - h, f, zeta)) / (2 * h) > 0.1


@pytest.mark.parametrize("vtol", [0.01, 0.05, 0.2])
@pytest.mark.parametrize(("f", "zeta"), DESIGN_POINTS)
def test_ei_leaves_vtol_at_a_flat_hump(f: float, zeta: float, vtol: float) -> None:
    """EI: V(f_n) = vtol, dV/df = 0 there (a hump), and V = 0 below and above."""
    s = shapers.ei(f, zeta, vtol)
    assert v_ref(s, f, zeta) == pytest.approx(vtol, abs=1e-9)
    assert v_simulated(s, f, zeta) == pytest.approx(vtol, abs=1e-9)
    h = 1e-5
    assert abs(v_ref(s, f * (1 + h), zeta) - v_ref(s, f * (1 - h), zeta)) / (2 * h) < 1e-6
    assert max(v_ref(s, f * 0.98, zeta), v_ref(s, f * 1.02, zeta)) < vtol
    for lo, hi in [(0.4, 1.0), (1.0, 2.0)]:
        res = minimize_scalar(lambda r: v_ref(s, r * f, zeta), bounds=(lo, hi), method="bounded",
                              options={"xatol": 1e-12})  # fmt: skip
        assert res.fun < 1e-6  # a zero (the search resolves r to ~1e-8)


def test_ei_undamped_is_the_closed_form_and_damping_matters() -> None:
    vtol, f = 0.05, 10.0
    s = shapers.ei(f, 0.0, vtol)
    np.testing.assert_allclose(s.amplitudes, [(1 + vtol) / 4, (1 - vtol) / 2, (1 + vtol) / 4],
                               atol=1e-12)  # fmt: skip
    np.testing.assert_allclose(s.times, [0.0, 0.05, 0.1], atol=1e-12)
    # the damping-compensated closed form (A_i ∝ b_i K^i) misses vtol at ζ = 0.1 by >1e-3,
    # so the EI test above would catch a design that only approximates the damped conditions
    zeta = 0.1
    k = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    b = np.array([(1 + vtol) / 4, (1 - vtol) / 2 * k, (1 + vtol) / 4 * k * k])
    td = 1.0 / (f * math.sqrt(1 - zeta**2))
    approx = shapers.Shaper("approx", b / b.sum(), [0.0, td / 2, td])
    assert abs(v_ref(approx, f, zeta) - vtol) > 1e-3


def _extrema(s: shapers.Shaper, f: float, zeta: float):
    """Local minima and maxima (r, V) of V(r·f) on 0.3 < r < 4, refined by a bounded search."""
    r = np.linspace(0.3, 4.0, 3701)
    v = np.array([v_ref(s, x * f, zeta) for x in r])
    found = []
    for sign in (1.0, -1.0):  # minima of sign·V
        sv = sign * v
        idx = np.flatnonzero((sv[1:-1] < sv[:-2]) & (sv[1:-1] <= sv[2:])) + 1
        out = []
        for i in idx:
            res = minimize_scalar(lambda x, sign=sign: sign * v_ref(s, x * f, zeta),
                                  bounds=(r[i - 1], r[i + 1]), method="bounded",
                                  options={"xatol": 1e-10})  # fmt: skip
            out.append((res.x, sign * res.fun))
        found.append(out)
    return found


@pytest.mark.parametrize("vtol", [0.02, 0.05, 0.1])
@pytest.mark.parametrize(("f", "zeta"), DESIGN_POINTS)
def test_two_hump_ei_zero_at_design_humps_at_vtol(f: float, zeta: float, vtol: float) -> None:
    """2-hump EI: V(f_n) = 0 (≤ vtol) and exactly two humps of height vtol, one each side."""
    s = shapers.two_hump_ei(f, zeta, vtol)
    assert v_ref(s, f, zeta) < 1e-9
    assert v_simulated(s, f, zeta) < 1e-9
    minima, maxima = _extrema(s, f, zeta)
    lo = max(r for r, _ in minima if r < 0.99)  # the outer zeros bound the insensitive band
    hi = min(r for r, _ in minima if r > 1.01)
    humps = [(r, v) for r, v in maxima if lo < r < hi]
    assert len(humps) == 2
    (r1, v1), (r2, v2) = humps
    assert r1 < 1.0 < r2
    assert v1 == pytest.approx(vtol, abs=1e-9)
    assert v2 == pytest.approx(vtol, abs=1e-9)


def test_two_hump_ei_undamped_matches_hand_derivation() -> None:
    """At ζ = 0, with c = cos(πr/2): V = |8a c³ + (1 - 8a)c|; a hump at c² = (8a-1)/(24a)
    of height |c|(2/3)(8a - 1) = vtol fixes a (solved here by bisection)."""
    vtol = 0.05
    a = brentq(lambda a: math.sqrt((8 * a - 1) / (24 * a)) * (2 / 3) * (8 * a - 1) - vtol,
               1 / 8 + 1e-12, 0.5)  # fmt: skip
    s = shapers.two_hump_ei(4.0, 0.0, vtol)
    np.testing.assert_allclose(s.amplitudes, [a, 0.5 - a, 0.5 - a, a], atol=1e-12)
    np.testing.assert_allclose(s.times, [0.0, 0.125, 0.25, 0.375], atol=1e-12)


def test_undamped_sensitivity_closed_forms() -> None:
    """Vector sums at ζ = 0 with θ the phase between impulses (derived by hand)."""
    r = np.linspace(0.0, 3.0, 301)
    f, v = 5.0, 0.05
    cases = {
        "zv": np.abs(np.cos(np.pi * r / 2)),
        "zvd": np.cos(np.pi * r / 2) ** 2,
        "mzv": np.abs(math.sqrt(2) + 2 * np.cos(0.75 * np.pi * r)) / (2 + math.sqrt(2)),
        "ei": np.abs((1 - v) / 2 + (1 + v) / 2 * np.cos(np.pi * r)),
    }
    for name, expected in cases.items():
        got = shapers.sensitivity(shapers.design(name, f, 0.0, v), f, 0.0, r)
        np.testing.assert_allclose(got, expected, atol=1e-12, err_msg=name)


@given(f=freqs, zeta=zetas, name=st.sampled_from(shapers.SHAPER_NAMES),
       r=st.lists(st.floats(0.0, 5.0), min_size=1, max_size=5))  # fmt: skip
def test_sensitivity_limits_and_agreement(f: float, zeta: float, name: str, r: list) -> None:
    """V → ΣA_i = 1 as f → 0; 0 ≤ V ≤ ΣA_i e^{-ζω(t_N - t_i)} ≤ 1; equals the formula."""
    s = shapers.design(name, f, zeta)
    assert shapers.sensitivity(s, f, zeta, [1e-9])[0] == pytest.approx(1.0, abs=1e-6)
    assert shapers.residual_vibration(s, 0.0, zeta) == pytest.approx(1.0, abs=4 * EPS)
    got = shapers.sensitivity(s, f, zeta, r)
    assert got.shape == (len(r),)
    for ri, vi in zip(r, got, strict=True):
        assert vi == pytest.approx(v_ref(s, ri * f, zeta), abs=1e-12)
        assert -1e-15 <= vi <= 1.0 + 1e-12
    assert shapers.residual_vibration(s, f, zeta) == pytest.approx(v_ref(s, f, zeta), abs=1e-12)


def test_smoothing_delays() -> None:
    f, zeta = 8.0, 0.02
    td = 1.0 / (f * math.sqrt(1 - zeta**2))
    k = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    d = shapers.smoothing(shapers.zv(f, zeta))
    assert d.duration == pytest.approx(td / 2, rel=1e-14)
    assert d.centroid == pytest.approx(k / (1 + k) * td / 2, rel=1e-14)
    assert d.spread == pytest.approx(math.sqrt(k) / (1 + k) * td / 2, rel=1e-12)
    assert shapers.smoothing(shapers.zvd(f, zeta)).duration == pytest.approx(td, rel=1e-14)


@settings(max_examples=40)
@given(name=st.sampled_from(shapers.SHAPER_NAMES), f=st.floats(2.0, 50.0), zeta=zetas,
       dt=st.floats(1e-4, 4e-3))  # fmt: skip
def test_apply_step_ramp_and_pulse(name: str, f: float, zeta: float, dt: float) -> None:
    s = shapers.design(name, f, zeta)
    n0, m = 7, math.ceil(s.duration / dt - 1e-9)  # step at sample n0; settled m samples later
    n = n0 + m + 50
    step = np.zeros(n)
    step[n0:] = 1.0
    y = s.apply(step, dt)
    assert np.all(y[:n0] == 0.0)
    assert np.all(np.diff(y) >= -1e-15) and np.all(y <= 1.0 + 4 * EPS)
    np.testing.assert_allclose(y[n0 + m :], 1.0, rtol=0, atol=4 * EPS)  # final value kept
    # ramp: linear interpolation is exact, so y = t - Σ A_i t_i once all impulses are in
    t = np.arange(n) * dt
    yr = s.apply(t, dt)
    snap = 1e-9 * dt  # apply() puts impulses within 1e-9 samples of a grid point on it
    np.testing.assert_allclose(yr[m + 1 :], t[m + 1 :] - s.centroid, rtol=0, atol=snap + 1e-12)
    # finite pulse: the area is kept and its centroid moves by the centroid delay
    pulse = np.zeros(n)
    pulse[n0 : n0 + 20] = np.linspace(1.0, 2.0, 20)
    yp = s.apply(pulse, dt)
    assert yp.sum() == pytest.approx(pulse.sum(), rel=1e-13)
    shift = (t @ yp) / yp.sum() - (t @ pulse) / pulse.sum()
    assert shift == pytest.approx(s.centroid, abs=snap + 1e-12)


def test_apply_constant_unchanged_and_grid_times() -> None:
    s = shapers.Shaper("grid", [0.25, 0.5, 0.25], [0.0, 0.003, 0.006])
    np.testing.assert_array_equal(s.apply(np.full(20, 3.0), 1e-3), np.full(20, 3.0))
    x = np.zeros(10)
    x[0] = 1.0  # an impulse at t = 0 comes out as the impulse train itself
    y = s.apply(np.concatenate((np.zeros(1), x)), 1e-3)[1:]
    np.testing.assert_allclose(y, [0.25, 0, 0, 0.5, 0, 0, 0.25, 0, 0, 0], atol=1e-15)


BAD = [
    (lambda: shapers.zv(0.0, 0.1), "f = 0.0"),
    (lambda: shapers.zvd(-3.0, 0.1), "f = -3.0"),
    (lambda: shapers.mzv(float("nan"), 0.1), "f = nan"),
    (lambda: shapers.zv(float("inf"), 0.1), "f = inf"),
    (lambda: shapers.zv("fast", 0.1), "f = 'fast'"),
    (lambda: shapers.zv(5.0, -0.01), "zeta = -0.01"),
    (lambda: shapers.zvd(5.0, 1.0), "zeta = 1.0"),
    (lambda: shapers.ei(5.0, float("nan")), "zeta = nan"),
    (lambda: shapers.ei(5.0, 0.1, 0.0), "vtol = 0.0"),
    (lambda: shapers.two_hump_ei(5.0, 0.1, 1.0), "vtol = 1.0"),
    (lambda: shapers.design("zv", 5.0, 0.1, vtol=-1.0), "vtol = -1.0"),
    (lambda: shapers.design("notch", 5.0, 0.1), "shaper name 'notch'"),
    (lambda: shapers.ei(5.0, 0.95), "zeta = 0.95"),  # beyond the EI solution branch
    (lambda: shapers.residual_vibration(shapers.zv(5.0, 0.1), -1.0, 0.1), "f = -1.0"),
    (lambda: shapers.sensitivity(shapers.zv(5.0, 0.1), 5.0, 0.1, [-1.0]), "ratios"),
    (lambda: shapers.zv(5.0, 0.1).apply(np.ones(5), 0.0), "dt = 0.0"),
    (lambda: shapers.zv(5.0, 0.1).apply(np.ones((2, 5)), 1e-3), "signal has shape"),
    (lambda: shapers.Shaper("x", [1.0], [0.1]), "times start at 0.1"),
    (lambda: shapers.Shaper("x", [0.5, 0.5], [0.0]), "2 amplitudes and 1 times"),
]


@pytest.mark.parametrize(("call", "expected"), BAD)
def test_bad_inputs_raise_one_line_parameter_error(call, expected: str) -> None:
    with pytest.raises(ParameterError) as info:
        call()
    message = str(info.value)
    assert "\n" not in message
    assert expected in message
    assert "allowed" in message


def test_design_dispatch_and_aliases() -> None:
    assert shapers.design("ZVD", 8.0, 0.02).name == "zvd"
    assert shapers.design("2hump_ei", 8.0, 0.02).name == "two_hump_ei"
    for name in shapers.SHAPER_NAMES:
        s = shapers.design(name, 8.0, 0.02)
        np.testing.assert_array_equal(s.times, getattr(shapers, name)(8.0, 0.02).times)

"""Tests of the surface profiles, the CSV reader, the disturbance table and lookup."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from scanvib.config.params import SurfaceParams
from scanvib.errors import ConfigError, ParameterError
from scanvib.rig.surface import (
    MARGIN,
    MAX_POINTS,
    PER_WAVELENGTH,
    disturbance_table,
    height_profile,
    load_profile_csv,
    lookup,
)

EPS = np.finfo(float).eps


def write_csv(path: Path, rows: list[tuple[object, object]], header: str = "x,h") -> Path:
    path.write_text(header + "\n" + "".join(f"{a},{b}\n" for a, b in rows))
    return path


@pytest.fixture
def profile_csv(tmp_path: Path) -> Path:
    x = np.linspace(0.0, 1.0, 50)
    return write_csv(
        tmp_path / "plate.csv", [(repr(float(a)), repr(float(1e-5 * a * a))) for a in x]
    )


def params_of(kind: str, csv: Path, **extra: object) -> SurfaceParams:
    return SurfaceParams(profile=kind, file=str(csv) if kind == "file" else "", **extra)


# --- grid and determinism ------------------------------------------------------------


@pytest.mark.parametrize("kind", ["none", "sine", "random", "bumps", "file"])
def test_grid_is_uniform_and_covers_the_plate_with_margin(kind: str, profile_csv: Path) -> None:
    p = params_of(kind, profile_csv, length=0.5)
    x, h = height_profile(p)
    assert x.shape == h.shape and x.size >= 2
    assert x[0] == pytest.approx(-0.025, abs=1e-15)
    assert x[-1] == pytest.approx(0.525, abs=1e-12)
    dx = np.diff(x)
    np.testing.assert_allclose(dx, dx[0], rtol=1e-9)
    limit = {
        "sine": p.wavelength / 64,
        "random": p.correlation_length / 16,
        "bumps": p.bump_width / 32,
        "file": 1.0 / 49,  # the file's sample interval
        "none": 0.55,
    }[kind]
    assert dx[0] <= limit * (1 + 1e-9)


@pytest.mark.parametrize("kind", ["none", "sine", "random", "bumps", "file"])
def test_each_profile_is_deterministic_under_its_seed(kind: str, profile_csv: Path) -> None:
    p = params_of(kind, profile_csv, seed=7, step_height=3e-6)
    x1, h1 = height_profile(p)
    x2, h2 = height_profile(params_of(kind, profile_csv, seed=7, step_height=3e-6))
    np.testing.assert_array_equal(x1, x2)
    np.testing.assert_array_equal(h1, h2)
    t1, t2 = disturbance_table(p), disturbance_table(p)
    np.testing.assert_array_equal(t1.accel, t2.accel)
    assert (t1.x0, t1.dx) == (t2.x0, t2.dx)
    if kind != "none":
        assert np.ptp(h1) > 0.0


def test_random_profile_changes_with_the_seed() -> None:
    _, h1 = height_profile(SurfaceParams(profile="random", seed=1))
    _, h2 = height_profile(SurfaceParams(profile="random", seed=2))
    assert not np.array_equal(h1, h2)
    # Independent draws: their correlation is O(1/sqrt(L/ℓ)), far from 1.
    assert abs(np.corrcoef(h1, h2)[0, 1]) < 0.5


def test_none_is_a_table_of_zeros() -> None:
    table = disturbance_table(SurfaceParams(profile="none"))
    assert table.accel.size >= 2
    assert not np.any(table.accel) and not np.any(table.height)
    assert lookup(0.3, table.x0, table.dx, table.accel) == 0.0


def test_table_is_read_only() -> None:
    table = disturbance_table(SurfaceParams(profile="sine"))
    with pytest.raises(ValueError):
        table.accel[0] = 1.0
    np.testing.assert_allclose(table.x, height_profile(SurfaceParams(profile="sine"))[0])


@pytest.mark.parametrize(
    ("kind", "field", "value"),
    [
        ("sine", "wavelength", 1e-5),  # 64 points a wavelength over 1.1 m: 7e6 points
        ("random", "correlation_length", 2e-6),  # 16 a correlation length: 8.8e6
        ("bumps", "bump_width", 1e-5),  # 32 a seam: 3.5e6
    ],
)
def test_too_fine_a_profile_is_refused_not_coarsened(kind: str, field: str, value: float) -> None:
    """A profile finer than MAX_POINTS can tabulate is refused (it used to be coarsened
    with a raw RuntimeWarning, so the features asked for were not simulated)."""
    import warnings

    p = SurfaceParams(profile=kind, length=1.0, **{field: value})
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no raw warning either
        with pytest.raises(ParameterError, match=f"surface.{field} = {value:g} m is too fine"):
            height_profile(p)


def test_finest_allowed_profile_fits_in_max_points() -> None:
    span = 1.0 * (1 + 2 * MARGIN)
    finest = span / (MAX_POINTS - 1) * PER_WAVELENGTH  # the bound the message gives
    wavelength = finest * 1.0001
    x, _ = height_profile(SurfaceParams(profile="sine", wavelength=wavelength, length=1.0))
    assert x.size == math.ceil(span / (wavelength / PER_WAVELENGTH)) + 1 <= MAX_POINTS
    with pytest.raises(ParameterError, match=f">= {finest:.3g} m"):
        height_profile(SurfaceParams(profile="sine", wavelength=finest * 0.99, length=1.0))


# --- sine -----------------------------------------------------------------------------


@pytest.mark.parametrize("wavelength", [5e-3, 0.037])
def test_sine_disturbance_matches_the_analytic_slope(wavelength: float) -> None:
    N, A = 4.0, 30e-6
    p = SurfaceParams(profile="sine", amplitude=A, wavelength=wavelength, normal_load=N)
    table = disturbance_table(p)
    k = 2 * np.pi / wavelength
    exact = -N * A * k * np.cos(k * table.x)
    # Second-order differences: the truncation error is dx²/6·|h'''| inside and
    # dx²/3·|h'''| at the one-sided ends, with |h'''| ≤ A·k³.
    bound = N * A * k**3 * table.dx**2 / 3
    assert np.max(np.abs(table.accel - exact)) <= bound
    # Same formula up to the rounding of the phase k·x (a few ulps of k·max|x|).
    atol = 4 * EPS * k * np.max(np.abs(table.x)) * A
    np.testing.assert_allclose(table.height, A * np.sin(k * table.x), rtol=0, atol=atol)


# --- random ---------------------------------------------------------------------------

ELL = 1e-3
LONG = SurfaceParams(profile="random", rms=7e-6, correlation_length=ELL, length=100.0, seed=3)


@pytest.fixture(scope="module")
def long_random() -> tuple[np.ndarray, np.ndarray, SurfaceParams]:
    x, h = height_profile(LONG)
    return x, h, LONG


def test_random_rms_is_exact(long_random: tuple[np.ndarray, np.ndarray, SurfaceParams]) -> None:
    _, h, p = long_random
    assert math.sqrt(np.mean(h * h)) == pytest.approx(p.rms, rel=1e-12)
    _, h_short = height_profile(SurfaceParams(profile="random", rms=2e-6, length=0.2))
    assert math.sqrt(np.mean(h_short**2)) == pytest.approx(2e-6, rel=1e-12)


def bartlett_std(s: float, span: float) -> float:
    """Std of the sample autocorrelation at lag s·ℓ of a Gaussian process with
    ρ(τ) = exp(-τ²/ℓ²) over a record of length ``span`` (Bartlett's formula):
    Var ≈ (1/L)∫[ρ(u)² + ρ(u+τ)ρ(u-τ) - 4ρ(τ)ρ(u)ρ(u-τ) + 2ρ(τ)²ρ(u)²] du
        = (ℓ√(π/2)/L)·[1 + 3e^{-2s²} - 4e^{-3s²/2}].
    """
    return math.sqrt(
        ELL
        * math.sqrt(math.pi / 2)
        / span
        * (1 + 3 * math.exp(-2 * s * s) - 4 * math.exp(-1.5 * s * s))
    )


@pytest.mark.parametrize("s", [0.5, 1.0, 2.0])
def test_random_autocorrelation_is_gaussian(
    s: float, long_random: tuple[np.ndarray, np.ndarray, SurfaceParams]
) -> None:
    x, h, _ = long_random
    dx = x[1] - x[0]
    lag = round(s * ELL / dx)
    s_grid = lag * dx / ELL
    r = np.dot(h[:-lag], h[lag:]) / np.dot(h, h)
    # L/ℓ = 1.1e5 correlation lengths: 4 standard deviations is a two-sided
    # false-alarm chance of 6e-5, and still resolves e.g. exp(-s) from exp(-s²).
    tol = 4 * bartlett_std(s_grid, x[-1] - x[0])
    assert abs(r - math.exp(-(s_grid**2))) <= tol


def test_random_slope_rms_matches_the_model(
    long_random: tuple[np.ndarray, np.ndarray, SurfaceParams],
) -> None:
    x, _, p = long_random
    dx, span = x[1] - x[0], x[-1] - x[0]
    table = disturbance_table(p)
    # Central difference of R(τ) = σ²exp(-τ²/ℓ²): E[D²] = σ²(1 - exp(-4dx²/ℓ²))/(2dx²)
    # (→ 2σ²/ℓ² as dx → 0).
    expected = p.normal_load**2 * p.rms**2 * (1 - math.exp(-4 * dx**2 / ELL**2)) / (2 * dx**2)
    measured = np.mean(table.accel[1:-1] ** 2)
    # The mean square of a Gaussian process has relative std sqrt(2∫ρ²du/L): ∫ρ² = ℓ√(π/2)
    # for h and 0.75ℓ√(π/2) for its slope; the ratio's relative std is at most their sum.
    c = ELL * math.sqrt(math.pi / 2) / span
    rel = math.sqrt(2 * 0.75 * c) + math.sqrt(2 * c)
    assert measured == pytest.approx(expected, rel=4 * rel)


# --- bumps ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("length", "spacing", "seams"), [(1.0, 0.07, 14), (0.3, 0.1, 3), (0.5, 0.6, 0)]
)
def test_bumps_peak_height_and_seam_count(length: float, spacing: float, seams: int) -> None:
    b, w = 40e-6, 4e-3
    p = SurfaceParams(
        profile="bumps", bump_height=b, bump_width=w, bump_spacing=spacing, length=length
    )
    x, h = height_profile(p)
    dx = x[1] - x[0]
    raised = np.diff((h > b / 2).astype(int))
    assert np.count_nonzero(raised == 1) == seams
    if seams:
        # The crest is b; the grid point nearest to it lies within dx/2 of the centre.
        assert b * math.cos(math.pi * dx / (2 * w)) ** 2 <= h.max() <= b
        on = x[h > 0]
        assert on.min() >= 0.0 and on.max() <= length
    else:
        assert not np.any(h)


def test_bumps_steps_build_a_staircase() -> None:
    b, w, s, t = 20e-6, 5e-3, 0.1, 7e-6
    p = SurfaceParams(
        profile="bumps", bump_height=b, bump_width=w, bump_spacing=s, step_height=t, length=0.5
    )
    x, h = height_profile(p)
    for j in range(5):
        # Between the end of seam j (at (j + 1/2)s + w/2) and the next cell, h = (j+1)·t.
        flat = (x > (j + 0.5) * s + w / 2) & (x < (j + 1) * s)
        np.testing.assert_allclose(h[flat], (j + 1) * t, rtol=1e-12)
    assert np.all(h[x < 0.5 * s - w / 2] == 0.0)
    np.testing.assert_allclose(h[x > 0.45 + w / 2], 5 * t, rtol=1e-12)
    assert h.max() <= b + 5 * t
    # Without the raised cosines the smoothed steps alone rise monotonically.
    _, steps = height_profile(SurfaceParams(**{**p.to_dict(), "bump_height": 0.0}))
    assert np.all(np.diff(steps) >= 0.0) and steps[-1] == pytest.approx(5 * t, rel=1e-12)


def test_overlapping_bumps_are_refused() -> None:
    p = SurfaceParams(profile="bumps", bump_width=0.05, bump_spacing=0.04)
    with pytest.raises(ParameterError, match="bump_width"):
        height_profile(p)


# --- file -----------------------------------------------------------------------------


def test_csv_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(11)
    x = np.cumsum(rng.uniform(1e-3, 5e-3, 40))
    h = rng.normal(0.0, 1e-5, 40)
    path = tmp_path / "p.csv"
    path.write_text(
        "h,comment,x\n"
        + "".join(f"{float(b)!r},row,{float(a)!r}\n" for a, b in zip(x, h, strict=True))
    )
    xr, hr = load_profile_csv(path)
    np.testing.assert_array_equal(xr, x)
    np.testing.assert_array_equal(hr, h)


def test_file_profile_interpolates_and_holds_end_values(tmp_path: Path) -> None:
    xf = np.array([0.1, 0.13, 0.3, 0.31, 0.55, 0.8])
    path = write_csv(tmp_path / "lin.csv", [(a, 1e-5 + 2e-4 * a) for a in xf])
    p = SurfaceParams(profile="file", file=str(path), length=1.0, normal_load=3.0)
    x, h = height_profile(p)
    assert x[1] - x[0] <= 0.01 * (1 + 1e-9)  # the file's smallest interval
    inside = (x >= 0.1) & (x <= 0.8)
    np.testing.assert_allclose(h[inside], 1e-5 + 2e-4 * x[inside], rtol=0, atol=1e-18)
    assert np.all(h[x < 0.1] == 1e-5 + 2e-4 * 0.1)
    assert np.all(h[x > 0.8] == 1e-5 + 2e-4 * 0.8)
    table = disturbance_table(p)
    dx = table.dx
    interior = (x > 0.1 + 2 * dx) & (x < 0.8 - 2 * dx)
    np.testing.assert_allclose(table.accel[interior], -3.0 * 2e-4, rtol=1e-7)
    np.testing.assert_allclose(
        table.accel[(x < 0.1 - 2 * dx) | (x > 0.8 + 2 * dx)], 0.0, atol=1e-18
    )


BAD_FILES = {
    "unsorted": ("x,h\n0,0\n0.2,0\n0.1,0\n0.3,0\n", "strictly increasing"),
    "duplicate": ("x,h\n0,0\n0.1,0\n0.1,1e-6\n0.3,0\n", "duplicates"),
    "nan": ("x,h\n0,0\n0.1,nan\n0.2,0\n0.3,0\n", "not finite"),
    "inf": ("x,h\n0,0\n0.1,0\ninf,0\n0.3,0\n", "not finite"),
    "non-numeric": ("x,h\n0,0\n0.1,abc\n0.2,0\n0.3,0\n", "not a number"),
    "empty-cell": ("x,h\n0,0\n0.1\n0.2,0\n0.3,0\n", "missing"),
    "missing-column": ("x,height\n0,0\n0.1,0\n0.2,0\n0.3,0\n", "no column h"),
    "no-header": ("0,0\n0.1,0\n0.2,0\n0.3,0\n0.4,0\n", "no column x or h"),
    "too-short": ("x,h\n0,0\n0.1,0\n0.2,0\n", "at least 4"),
    "empty": ("", "empty"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_files_are_refused_with_one_line(case: str, tmp_path: Path) -> None:
    text, problem = BAD_FILES[case]
    path = tmp_path / f"{case}.csv"
    path.write_text(text)
    for call in (
        lambda: load_profile_csv(path),
        lambda: height_profile(SurfaceParams(profile="file", file=str(path))),
    ):
        with pytest.raises(ConfigError) as err:
            call()
        message = str(err.value)
        assert "\n" not in message
        assert str(path) in message
        assert problem in message


def test_missing_file_and_missing_path_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "absent.csv"
    with pytest.raises(ConfigError, match="does not exist") as err:
        height_profile(SurfaceParams(profile="file", file=str(path)))
    assert "\n" not in str(err.value) and str(path) in str(err.value)
    with pytest.raises(ConfigError, match=r"surface\.file"):
        height_profile(SurfaceParams(profile="file"))


# --- lookup ---------------------------------------------------------------------------


@given(
    values=arrays(np.float64, st.integers(2, 40), elements=st.floats(-1e3, 1e3)),
    x0=st.floats(-10.0, 10.0),
    dx=st.floats(1e-3, 10.0),
    t=st.lists(st.floats(-1.0, 2.0), min_size=1, max_size=20),
)
def test_lookup_matches_numpy_interp(
    values: np.ndarray, x0: float, dx: float, t: list[float]
) -> None:
    n = values.size
    grid = x0 + dx * np.arange(n)
    vmax = float(np.max(np.abs(values)))
    for ti in t:
        x = x0 + ti * (n - 1) * dx
        got = lookup(x, x0, dx, values)
        # Rounding in (x - x0)/dx and in the grid moves the position by a few
        # ulps of (|x| + |x0|)/dx + n cells; one cell changes the value by ≤ 2·vmax.
        tol = 8 * EPS * ((abs(x) + 2 * abs(x0)) / dx + n) * 2 * vmax + 4 * EPS * vmax
        assert abs(got - np.interp(x, grid, values)) <= tol
    for k in (1.0, 3.5, 1e6):
        assert lookup(x0 - k * dx, x0, dx, values) == values[0]
        assert lookup(x0 + (n - 1 + k) * dx, x0, dx, values) == values[-1]
    assert lookup(-math.inf, x0, dx, values) == values[0]
    assert lookup(math.inf, x0, dx, values) == values[-1]


def test_lookup_is_exact_on_the_nodes_and_nan_for_nan() -> None:
    values = np.array([1.0, -2.0, 4.0, 0.5])
    for i, v in enumerate(values):
        assert lookup(0.25 * i, 0.0, 0.25, values) == v
    assert lookup(0.125, 0.0, 0.25, values) == -0.5
    assert math.isnan(lookup(math.nan, 0.0, 0.25, values))

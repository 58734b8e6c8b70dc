"""Surface: the plate's height profile h(x) and the disturbance it puts on the head.

Contact model (see :class:`~scanvib.config.params.SurfaceParams`): the head is pressed
on the plate with a normal load N. On a slope h'(x) the contact normal tilts,
so the plate pushes the head along the scan axis with -N·h'(x). Per head mass
this is the disturbance acceleration

    a_d(x_s) = -(N/m_s)·h'(x_s),   x_s = x_t + x̃_s,

evaluated at the head's absolute position x_s and added to f in Eq. (2).

The profile is tabulated once, before a run, on a uniform grid (see
:func:`grid_spacing`); the compiled simulation kernel then reads the table
with :func:`lookup` at every integration stage. x is the position along the
plate in metres, with x = 0 where the scan starts.
"""

from __future__ import annotations

import math
import os
from typing import NamedTuple

import numpy as np
from numba import njit
from scipy.ndimage import gaussian_filter1d

from scanvib.config.params import SurfaceParams
from scanvib.errors import ConfigError, ParameterError
from scanvib.io.tables import read_table

__all__ = [
    "MARGIN",
    "MAX_POINTS",
    "PROFILE_MAX_BYTES",
    "PROFILE_MESSAGES",
    "SurfaceTable",
    "disturbance_table",
    "grid_spacing",
    "height_profile",
    "load_profile_csv",
    "lookup",
]

#: Margin on each side of the plate, as a fraction of ``length``.
MARGIN = 0.05
#: Most grid points a profile may use; a finer profile is refused.
MAX_POINTS = 2_000_000
#: Fewest grid intervals over the span (coarsest spacing is span/MIN_INTERVALS).
MIN_INTERVALS = 1024
#: Grid points per sine wavelength, per correlation length, per seam width.
PER_WAVELENGTH, PER_CORRELATION, PER_SEAM = 64, 16, 32
#: The Gaussian kernel of the random profile is cut at this many standard deviations.
TRUNCATE = 5.0


class SurfaceTable(NamedTuple):
    """The disturbance a_d tabulated on a uniform grid, for :func:`lookup`.

    The compiled simulation kernel takes this record as it is.

    Attributes
    ----------
    x0 : float
        Position of the first grid point, m.
    dx : float
        Grid spacing, m (> 0).
    accel : numpy.ndarray
        a_d = -(N/m_s)·dh/dx at x0 + i·dx, m/s² (read-only, at least 2 points).
    height : numpy.ndarray
        h at the same points, m (read-only), for plotting.

    Examples
    --------
    >>> from scanvib.config.params import SurfaceParams
    >>> table = disturbance_table(SurfaceParams(profile="sine", length=0.1))
    >>> bool(lookup(0.05, table.x0, table.dx, table.accel) == np.interp(0.05, table.x, table.accel))
    True
    """

    x0: float
    dx: float
    accel: np.ndarray
    height: np.ndarray

    @property
    def x(self) -> np.ndarray:
        """The grid positions x0 + i·dx, m."""
        return self.x0 + self.dx * np.arange(self.accel.shape[0])


@njit(cache=True, inline="always")  # hot: at every stage of every step
def lookup(x: float, x0: float, dx: float, values: np.ndarray) -> float:
    """Linear interpolation of ``values`` on the uniform grid x0 + i·dx.

    Parameters
    ----------
    x : float
        Where to evaluate, m.
    x0, dx : float
        First grid point and spacing (dx > 0), m.
    values : numpy.ndarray
        Tabulated values, at least one point.

    Returns
    -------
    float
        With s = (x - x0)/dx, i = ⌊s⌋: v_i + (s - i)·(v_{i+1} - v_i) inside the
        grid, v_0 for x ≤ x0 and v_{n-1} for x ≥ x0 + (n-1)·dx (end values
        held), NaN for x = NaN. No allocation.
    """
    last = values.shape[0] - 1
    s = (x - x0) / dx
    if s > 0.0:
        if s < last:
            i = int(s)
            return values[i] + (s - i) * (values[i + 1] - values[i])
        return values[last]
    if s <= 0.0:
        return values[0]
    return math.nan  # x is NaN


def grid_spacing(params: SurfaceParams, feature: float | None = None) -> tuple[float, int]:
    """The uniform grid for a profile: spacing and number of points.

    The grid covers [-m, L + m] with L = ``length`` and m = MARGIN·L, so a head
    slightly behind x = 0 or beyond x = L still sees the plate. The spacing
    resolves the profile's finest feature:

        dx* = min(feature, span/1024),  feature = λ/64 ('sine'), ℓ/16 ('random'),
        w/32 ('bumps'), the smallest sample interval of the file ('file'),

    and a profile that would need more than MAX_POINTS = 2e6 points is refused
    (ParameterError naming the field), as a coarser grid would not resolve the
    features that were asked for. The number of points is n = ⌈span/dx*⌉ + 1 and the spacing
    actually used is dx = span/(n - 1) ≤ dx*. 'none' uses n = 2.

    Parameters
    ----------
    params : SurfaceParams
        The surface section.
    feature : float, optional
        The feature spacing for 'file' (the file's smallest x interval), m.

    Returns
    -------
    dx : float
        Grid spacing, m.
    n : int
        Number of grid points.
    """
    span = params.length * (1.0 + 2.0 * MARGIN)
    kind = params.profile
    if kind == "none":
        return span, 2
    want = {
        "sine": params.wavelength / PER_WAVELENGTH,
        "random": params.correlation_length / PER_CORRELATION,
        "bumps": params.bump_width / PER_SEAM,
    }.get(kind, feature if feature is not None else math.inf)
    want = min(want, span / MIN_INTERVALS)
    if span / want + 1.0 > MAX_POINTS:
        # A coarser grid would not resolve the profile the user asked for: refuse.
        finest = span / (MAX_POINTS - 1)
        field, value, per = {
            "sine": ("surface.wavelength", params.wavelength, PER_WAVELENGTH),
            "random": ("surface.correlation_length", params.correlation_length, PER_CORRELATION),
            "bumps": ("surface.bump_width", params.bump_width, PER_SEAM),
        }.get(kind, ("the smallest x interval of surface.file", want, 1))
        raise ParameterError(
            f"{field} = {value:g} m is too fine for surface.length = {params.length:g} m: "
            f"the profile would need {span / want + 1.0:.3g} grid points, over the "
            f"{MAX_POINTS} scanvib tabulates; allowed: {field} >= {per * finest:.3g} m, or a "
            f"surface.length <= {params.length * (want / finest):.3g} m"
        )
    n = math.ceil(span / want - 1e-9) + 1
    return span / (n - 1), n


def height_profile(params: SurfaceParams) -> tuple[np.ndarray, np.ndarray]:
    """The height profile h(x) on its uniform grid (see :func:`grid_spacing`).

    Profiles (x in m, from the scan start):

    * ``none``: h = 0 (two points).
    * ``sine``: h = A·sin(2πx/λ), A = ``amplitude``, λ = ``wavelength``.
    * ``random``: a stationary Gaussian profile drawn with
      ``numpy.random.default_rng(seed)``. White noise is smoothed with a
      Gaussian kernel of standard deviation ℓ/2 (ℓ = ``correlation_length``),
      cut at 5 standard deviations; the noise is drawn on a padded grid so the
      kept part has no edge effect. The sample mean is removed and the result
      scaled so that sqrt(mean(h²)) = ``rms`` exactly. The autocorrelation is

          R(τ) = h_rms²·exp(-τ²/ℓ²),

      i.e. the two-sided PSD over spatial frequency ν (cycles/m) is

          S(ν) = √π·ℓ·h_rms²·exp(-(πνℓ)²),  m²/(1/m),  ∫S dν = h_rms²,

      and the RMS slope is √2·h_rms/ℓ. The realisation depends on the seed
      and on the grid (hence on ``length``).
    * ``bumps``: n = ⌊L/s⌋ weld seams (s = ``bump_spacing``; none if L < s)
      centred at c_j = (j + 1/2)·s, j = 0 … n-1. Each seam is a raised cosine
      b·cos²(π(x - c_j)/w) for |x - c_j| ≤ w/2 (b = ``bump_height``,
      w = ``bump_width``), plus a smoothed step of height t = ``step_height``
      that rises as t·(1 + sin(π(x - c_j)/w))/2 over the same width. So
      h(c_j) = b + (j + 1/2)·t, and after the last seam h = n·t. The seams
      must not overlap (w ≤ s).
    * ``file``: the CSV read by :func:`load_profile_csv`, resampled by linear
      interpolation; outside the file's x range the end values are held.

    Parameters
    ----------
    params : SurfaceParams
        The surface section.

    Returns
    -------
    x, h : numpy.ndarray
        Grid positions (uniform, from -MARGIN·L to (1 + MARGIN)·L) and heights, m.

    Raises
    ------
    ConfigError
        For 'file': no file given, or the file is unusable (see :func:`load_profile_csv`).
    ParameterError
        For 'bumps': ``bump_width`` > ``bump_spacing``.
    """
    x0, dx, h = _profile(params)
    return x0 + dx * np.arange(h.size), h


def _profile(params: SurfaceParams) -> tuple[float, float, np.ndarray]:
    """First grid point, spacing and heights of the profile (see :func:`height_profile`)."""
    kind = params.profile
    data = None
    feature = None
    if kind == "file":
        if not params.file:
            raise ConfigError("surface.profile = 'file' needs surface.file (a CSV of x,h)")
        data = load_profile_csv(params.file)
        feature = float(np.min(np.diff(data[0])))
    if kind == "bumps" and params.bump_width > params.bump_spacing:
        raise ParameterError(
            f"surface.bump_width = {params.bump_width!r} is out of range; allowed: "
            f"<= surface.bump_spacing = {params.bump_spacing!r} (seams must not overlap)"
        )
    dx, n = grid_spacing(params, feature)
    x0 = -MARGIN * params.length
    x = x0 + dx * np.arange(n)
    if kind == "sine":
        h = params.amplitude * np.sin(2.0 * np.pi * x / params.wavelength)
    elif kind == "random":
        h = _random_profile(n, dx, params.rms, params.correlation_length, params.seed)
    elif kind == "bumps":
        h = _bumps_profile(x, params)
    elif data is not None:
        h = np.interp(x, data[0], data[1])
    else:
        h = np.zeros(n)
    return x0, dx, h


def _random_profile(n: int, dx: float, rms: float, corr: float, seed: int) -> np.ndarray:
    """Seeded Gaussian profile with R(τ) = rms²·exp(-τ²/corr²) on n points."""
    sigma = 0.5 * corr / dx  # kernel std in samples: Gaussian * Gaussian -> std √2·σ
    pad = math.ceil(TRUNCATE * sigma) + 1
    noise = np.random.default_rng(seed).standard_normal(n + 2 * pad)
    h = gaussian_filter1d(noise, sigma, mode="constant", truncate=TRUNCATE)[pad : pad + n]
    h -= h.mean()
    scale = math.sqrt(float(np.mean(h * h)))
    return h * (rms / scale) if scale > 0.0 else np.zeros(n)


def _bumps_profile(x: np.ndarray, params: SurfaceParams) -> np.ndarray:
    """Raised-cosine seams and smoothed steps (see :func:`height_profile`)."""
    w, s = params.bump_width, params.bump_spacing
    count = math.floor(params.length / s + 1e-9)
    # Seam j lies inside cell j = ⌊x/s⌋ (as w ≤ s): only that seam is partly there.
    j = np.floor(x / s)
    inside = (j >= 0) & (j < count)
    u = np.clip((x - (j + 0.5) * s) / w, -0.5, 0.5)  # -1/2 before the seam, 1/2 after
    bump = params.bump_height * 0.5 * (1.0 + np.cos(2.0 * np.pi * u))  # = b·cos²(πu)
    ramp = params.step_height * 0.5 * (1.0 + np.sin(np.pi * u))
    done = params.step_height * np.clip(j, 0, count)  # steps of the seams already passed
    return done + np.where(inside, bump + ramp, 0.0)


#: Largest profile file read, bytes (checked before reading).
PROFILE_MAX_BYTES = 256_000_000
#: The wording of the profile's refusals (:data:`scanvib.io.tables.MESSAGES`). None quotes
#: the file: ``surface.file`` may name any file (``/etc/shadow``), and its content stays out.
PROFILE_MESSAGES = {
    "missing": "{where} does not exist",
    "unreadable": "{where} cannot be read: {error}",
    "not_utf8": "{where} cannot be read: {error}",
    "empty": "{where} is empty; expected a header with columns x,h",
    "no_column": (
        "{where} has no column {missing} in its header row ({width} columns); expected columns x,h"
    ),
    "duplicate": "{where} has the column {column} twice in its header (columns {first} and "
    "{second}); expected one x and one h",
    "blank": "{where}, line {line}: {column} is missing",
    "not_number": "{where}, line {line}: {column} is not a number; allowed: a decimal number",
    "not_finite": "{where}, line {line}: {column} is not finite (NaN or infinity)",
    "few_rows": "{where} has {rows} data rows; at least {min_rows} are needed",
}


def load_profile_csv(path: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray]:
    """Read a height profile from a CSV file with a header naming ``x`` and ``h``.

    Other columns are ignored; blank lines are skipped; header names are
    compared in lower case, and a UTF-8 byte-order mark is dropped
    (:func:`scanvib.io.tables.read_table`). Both columns are in metres; x must
    be strictly increasing.

    Parameters
    ----------
    path : str or os.PathLike
        The CSV file.

    Returns
    -------
    x, h : numpy.ndarray
        Positions and heights, m.

    Raises
    ------
    ConfigError
        With a one-line message naming the file, if it is missing, unreadable,
        not a regular file, binary or larger than :data:`PROFILE_MAX_BYTES`,
        lacks an ``x`` or ``h`` column, has a non-numeric, NaN or infinite value,
        an x that is not strictly increasing (unsorted or duplicate), or fewer
        than 4 rows.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from scanvib.rig.surface import load_profile_csv
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = Path(folder) / "plate.csv"
    ...     _ = path.write_text("X,H\\n0,0\\n0.1,1e-6\\n\\n0.2,0\\n0.3,-1e-6\\n")
    ...     x, h = load_profile_csv(path)
    >>> x.tolist(), h.tolist()
    ([0.0, 0.1, 0.2, 0.3], [0.0, 1e-06, 0.0, -1e-06])
    """
    where = f"surface file {os.fspath(path)!r}"

    def check_size(size: int) -> None:
        if size > PROFILE_MAX_BYTES:
            raise ConfigError(
                f"{where} is too large to read ({size / 1e6:.1f} MB); "
                f"allowed: at most {PROFILE_MAX_BYTES / 1e6:g} MB"
            )

    table = read_table(path, ("x", "h"), where=where, min_rows=4, comment=None, lower=True,
                       ragged=True, check_size=check_size, messages=PROFILE_MESSAGES)  # fmt: skip
    x, h = table["x"].copy(), table["h"].copy()
    bad = np.flatnonzero(np.diff(x) <= 0.0)
    if bad.size:
        k = int(bad[0])
        problem = "duplicates" if x[k + 1] == x[k] else "is below"
        raise ConfigError(
            f"{where}, line {table.lines[k + 1]}: x = {float(x[k + 1])!r} {problem} the previous "
            f"x = {float(x[k])!r}; x must be strictly increasing"
        )
    return x, h


def disturbance_table(params: SurfaceParams) -> SurfaceTable:
    """Tabulate a_d = -(N/m_s)·dh/dx on the profile's grid.

    The slope is ``numpy.gradient`` (second-order central differences, second
    order at the ends too), so for a sine the relative error is at most
    (2π·dx/λ)²/3. Profile 'none' gives a two-point table of zeros.

    Parameters
    ----------
    params : SurfaceParams
        The surface section; ``normal_load`` is N/m_s in m/s².

    Returns
    -------
    SurfaceTable
        x0, dx, the disturbance (m/s²) and the height (m), both read-only.
    """
    x0, dx, h = _profile(params)
    slope = np.gradient(h, dx, edge_order=2 if h.size > 2 else 1)
    accel = np.ascontiguousarray(-params.normal_load * slope, dtype=np.float64)
    height = np.ascontiguousarray(h, dtype=np.float64)
    accel.flags.writeable = False
    height.flags.writeable = False
    return SurfaceTable(x0=float(x0), dx=float(dx), accel=accel, height=height)

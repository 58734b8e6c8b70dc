"""Plant functions of Eqs. (1)-(3)."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from scanvib.model.plant import (
    COULOMB,
    DEADZONE,
    VISCOUS_COULOMB,
    deadzone,
    drive_acceleration,
    friction_law,
    relative_acceleration,
    spring_acceleration,
)

finite = st.floats(-1e3, 1e3, allow_nan=False)


@given(g=finite, d=st.floats(0.0, 10.0))
def test_deadzone_is_the_piecewise_map_of_eq3(g: float, d: float) -> None:
    expected = g - d if g > d else (g + d if g < -d else 0.0)
    assert deadzone(g, d) == expected
    # Odd, and never larger in magnitude than its input.
    assert deadzone(-g, d) == -deadzone(g, d)
    assert abs(deadzone(g, d)) <= abs(g)


def test_deadzone_is_continuous_and_one_lipschitz() -> None:
    d = 0.9
    g = np.linspace(-3, 3, 20001)
    f = np.array([deadzone(x, d) for x in g])
    assert np.max(np.abs(np.diff(f))) <= np.max(np.diff(g)) + 1e-15
    assert np.all(f[np.abs(g) <= d] == 0.0)


def test_spring_and_dead_zone_law() -> None:
    ks, cs = 2518.0, 1.88
    for xs, vs in [(1e-3, 0.0), (0.0, 0.02), (-2e-4, 0.01)]:
        g = -cs * vs - ks * xs
        assert spring_acceleration(xs, vs, ks, cs) == g
        assert friction_law(g, 0.05, DEADZONE, 0.9, 0.0, 0.0, 0.0, 1e-4) == deadzone(g, 0.9)
    # Inside the dead band, d/(k_s/m_s) ≈ 0.36 mm, the head does not accelerate.
    g = spring_acceleration(0.99 * 0.9 / ks, 0.0, ks, cs)
    assert friction_law(g, 0.05, DEADZONE, 0.9, 0.0, 0.0, 0.0, 1e-4) == 0.0


@given(applied=finite, vel=st.floats(-1.0, 1.0, allow_nan=False))
def test_every_friction_law_is_linear_without_friction(applied: float, vel: float) -> None:
    for law in (DEADZONE, COULOMB, VISCOUS_COULOMB):
        assert friction_law(applied, vel, law, 0.0, 0.0, 0.0, 0.0, 1e-4) == applied


def test_karnopp_stick_and_slip() -> None:
    fs, fc, fv, band = 0.9, 0.7, 2.0, 1e-4
    # Stuck: below the break-away force nothing moves the head.
    assert friction_law(0.5, 0.5 * band, COULOMB, 0.0, fs, fc, fv, band) == 0.0
    assert friction_law(1.2, 0.0, COULOMB, 0.0, fs, fc, fv, band) == 1.2 - fs
    # Slipping: kinetic friction opposes the head's motion, plus viscous drag.
    assert friction_law(0.5, 0.01, COULOMB, 0.0, fs, fc, fv, band) == 0.5 - fc
    assert friction_law(0.5, -0.01, COULOMB, 0.0, fs, fc, fv, band) == 0.5 + fc
    expected = 0.5 - fc - fv * 0.01
    assert friction_law(0.5, 0.01, VISCOUS_COULOMB, 0.0, fs, fc, fv, band) == expected


def test_drive_and_relative_acceleration() -> None:
    assert drive_acceleration(0.1, 2.0, 0.55, 0.3) == -0.3 * 0.1 + 0.55 * 2.0
    assert relative_acceleration(1.5, 0.25) == 1.25


def test_the_stick_band_is_open_and_kinetic_friction_opposes_the_motion() -> None:
    fs, fc, band = 0.9, 0.7, 1e-4
    # At exactly |ẋ_s| = v_stick the head slips (the band is |ẋ_s| < v_stick).
    assert friction_law(0.5, band, COULOMB, 0.0, fs, fc, 0.0, band) == 0.5 - fc
    assert friction_law(0.5, -band, COULOMB, 0.0, fs, fc, 0.0, band) == 0.5 + fc
    # A kinetic level of 0.3 against either direction: f = applied ∓ 0.3.
    for vel, expected in [(0.02, 2.0 - 0.3), (-0.02, 2.0 + 0.3)]:
        assert friction_law(2.0, vel, VISCOUS_COULOMB, 0.0, 1.0, 0.3, 0.0, band) == expected

"""The NumPy emulation of the exported C step against the Python controller (issue 23).

In double precision :func:`scanvib.export.selfcheck.emulate` must give the outputs and
fault flags of :class:`scanvib.discrete.controller.Controller` bit for bit, whatever the
design's limits (rate limit, saturation, spike and stuck checks, clip levels, feed-through,
fallback row) and whatever the readings (NaN, inf, spikes, repeats, readings at the clip
level). These tests drive every branch of the step with such designs and readings; the
mutation run of room ``export`` found them untested (the presets leave the rate limit off
and feed no repeated or clipped readings).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from scanvib.config.params import PRESETS
from scanvib.discrete.controller import Controller
from scanvib.discrete.sampled import N_MEAS, DiscreteDesign, design_discrete
from scanvib.export.c import PRECISIONS
from scanvib.export.selfcheck import emulate, emulated_check

DOUBLE = PRECISIONS["float64"]
SINGLE = PRECISIONS["float32"]


def readings(n: int, seed: int) -> np.ndarray:
    """(n, 4) raw readings [vel, drive_acc, head_acc, command]: noise around a ramp,
    with NaN and inf holes, spikes, runs of exact repeats and readings at ±clip."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    m = np.column_stack([
        0.02 * np.sin(7.0 * t) + 1e-3 * rng.standard_normal(n),
        0.3 + 0.05 * rng.standard_normal(n),
        -0.2 + 0.05 * rng.standard_normal(n),
        np.where(t < 0.3 * t[-1], 0.0, 0.02),
    ])  # fmt: skip
    m[40:45, 1] = np.nan  # drive accelerometer missing
    m[80, 2] = np.inf  # head accelerometer overflow
    m[120, 1] += 30.0  # a drive-acc jump of 30 m/s²
    m[160, 2] -= 30.0  # a head-acc spike
    m[200:215, 2] = m[199, 2]  # head reading stuck
    m[260:275, 1] = m[259, 1]  # drive reading stuck
    m[300:315, 1] = 0.5  # drive reading at its clip level: repeats, but not stuck
    m[340:355, 2] = -0.45  # head reading at its clip level
    m[380, 3] = np.nan  # a missing speed command
    m[381:383, 0] = np.nan  # encoder missing
    m[420, 0] += 5.0  # encoder jump
    return m


def varied(base: DiscreteDesign, seed: int, **changes: object) -> DiscreteDesign:
    """``base`` with finite limits, feed-through and a fallback row of its own."""
    rng = np.random.default_rng(seed)
    du = base.Du + 0.3 * rng.standard_normal(N_MEAS)
    fu = base.Fu + 0.2 * rng.standard_normal(base.Fu.shape[0])
    fields = dict(u_max=0.5, rate_max=40.0, spike=3.0, stuck=5, recover=4, Du=du, Fu=fu,
                  clip=np.array([0.5, 0.45]), initial_u=0.05)  # fmt: skip
    fields.update(changes)
    return replace(base, **fields)


def python(design: DiscreteDesign, m: np.ndarray, offsets: np.ndarray):
    ctrl = Controller(design)
    ctrl.offsets[:] = offsets
    return ctrl.trace(m, states=False)


def rows(m: np.ndarray) -> np.ndarray:
    """``m`` laid out as the vectors' columns (t first, u, fault, saturated after)."""
    return np.column_stack([np.arange(len(m)) * 1e-3, m, np.zeros((len(m), 3))])


MEMS = design_discrete(PRESETS["mems"])
DESIGNS = {
    "limits": varied(MEMS, 1),
    "no-anti-windup": varied(MEMS, 2, anti_windup=False),
    "tight-rate": varied(MEMS, 3, rate_max=5.0, u_max=2.0),
    "long-recover": varied(MEMS, 4, recover=30, stuck=3, spike=1.0),
    "unclipped": varied(MEMS, 5, clip=np.array([np.inf, np.inf]), stuck=8),
    "no-monitor": varied(MEMS, 6, monitor=False),
    "stuck-at-one-repeat": varied(MEMS, 7, stuck=1, recover=2),
    "paper": design_discrete(PRESETS["paper"].with_values("controller", sample_rate=2000.0)),
}


@pytest.mark.parametrize("name", sorted(DESIGNS))
@pytest.mark.parametrize("seed", [11, 12])
def test_double_emulation_is_the_python_controller_bit_for_bit(name: str, seed: int) -> None:
    design, m = DESIGNS[name], readings(500, seed)
    offsets = np.array([0.31, -0.19])
    want = python(design, m, offsets)
    got = emulate(design, DOUBLE, rows(m), offsets)
    assert np.array_equal(got.fault, want.fault)
    assert np.array_equal(got.u, want.u, equal_nan=True)


def test_the_readings_reach_every_branch_of_the_monitor() -> None:
    """The cases above are not vacuous: the fault flag rises and falls, saturation and the
    rate limit act, and a design without them gives other outputs."""
    design, m = DESIGNS["limits"], readings(500, 11)
    want = python(design, m, np.zeros(2))
    assert want.fault.any() and not want.fault.all()
    free = python(replace(design, u_max=np.inf, rate_max=np.inf), m, np.zeros(2))
    assert not np.array_equal(free.u, want.u)
    assert np.max(np.abs(np.diff(want.u))) <= design.rate_max * design.period * (1 + 1e-12)
    unstuck = python(replace(design, stuck=0), m, np.zeros(2))
    assert not np.array_equal(unstuck.fault, want.fault)
    unclipped = python(replace(design, clip=np.array([np.inf, np.inf])), m, np.zeros(2))
    assert not np.array_equal(unclipped.fault, want.fault)


@pytest.mark.parametrize("name", ["limits", "tight-rate", "long-recover"])
def test_single_emulation_stays_within_its_bound_and_flags(name: str) -> None:
    design, m = DESIGNS[name], readings(500, 13)
    offsets = np.array([0.3, -0.2])
    want = python(design, m, offsets)
    data = rows(m)
    data[:, 5], data[:, 6] = want.u, want.fault
    check = emulated_check(design, SINGLE, data, offsets)
    assert check.mismatches == 0
    assert check.max_error <= SINGLE.tolerance
    assert check.passed


def test_emulated_check_counts_mismatches_and_misses() -> None:
    design, m = DESIGNS["limits"], readings(500, 14)
    want = python(design, m, np.zeros(2))
    data = rows(m)
    data[:, 5], data[:, 6] = want.u, want.fault
    exact = emulated_check(design, DOUBLE, data, np.zeros(2))
    assert (exact.max_error, exact.mismatches, exact.passed) == (0.0, 0, True)
    flipped = data.copy()
    flipped[[3, 7, 9], 6] = 1.0 - flipped[[3, 7, 9], 6]
    assert emulated_check(design, DOUBLE, flipped, np.zeros(2)).mismatches == 3
    off = data.copy()
    off[10, 5] = np.nan  # a NaN reference counts as an infinite error
    nan = emulated_check(design, DOUBLE, off, np.zeros(2))
    assert nan.max_error == np.inf and not nan.passed
    # an error of exactly the tolerance passes, as in test_vectors.c (error <= tolerance)
    moved = data.copy()
    moved[10, 5] += 1e-6
    scale = max(abs(moved[10, 5]), DOUBLE.floor * design.u_max)
    err = abs(want.u[10] - moved[10, 5]) / scale
    at = emulated_check(design, replace(DOUBLE, tolerance=err), moved, np.zeros(2))
    assert (at.max_error, at.passed) == (err, True)
    below = replace(DOUBLE, tolerance=float(np.nextafter(err, 0.0)))
    assert not emulated_check(design, below, moved, np.zeros(2)).passed


def first_samples(kind: str, design: DiscreteDesign) -> np.ndarray:
    """Readings whose first samples test the monitor's initial state: a start with exact
    zeros (repeats of the zero the repeat check starts from), a start with a missing
    reading, and a missing first reading followed by a velocity step just over the
    spike check's reach after one bad sample (2 spike steps)."""
    m = readings(500, 21)[:120].copy()
    if kind == "zeros":
        m[:6, 1:3] = 0.0
    elif kind == "nan-first":
        m[0, 1] = np.nan
    else:  # "nan-then-step"
        m[0, 2] = np.nan
        m[1, 0] = m[0, 0] + 2.5 * design.spike * design.period
    return m


@pytest.mark.parametrize("kind", ["zeros", "nan-first", "nan-then-step"])
@pytest.mark.parametrize("name", ["limits", "long-recover", "unclipped"])
def test_emulation_starts_from_the_controllers_initial_state(kind: str, name: str) -> None:
    design = DESIGNS[name]
    m = first_samples(kind, design)
    want = python(design, m, np.zeros(2))
    got = emulate(design, DOUBLE, rows(m), np.zeros(2))
    assert got.fault.dtype == np.bool_  # flags, as Controller.trace gives them
    assert np.array_equal(got.fault, want.fault)
    assert np.array_equal(got.u, want.u, equal_nan=True)
    assert np.isfinite(got.u).all()  # a missing first reading must not poison the state


def test_a_jump_of_exactly_the_reach_is_accepted_a_larger_one_flagged() -> None:
    """The checks flag a jump *over* the spike threshold (velocity: over its reach per
    sample): a jump of exactly the threshold is healthy, in Python and in the C."""
    design = replace(DESIGNS["limits"], spike=1.0, stuck=0)
    reach = design.spike * design.period
    m = np.zeros((12, 4))
    m[:, 1:3] = 0.0
    m[3, 0] = reach  # drive velocity: exactly the reach after a healthy sample
    m[6, 2] = design.spike  # head acceleration: exactly the spike threshold
    m[9, 1] = np.nextafter(design.spike, np.inf)  # just over it: flagged
    want = python(design, m, np.zeros(2))
    got = emulate(design, DOUBLE, rows(m), np.zeros(2))
    assert not want.fault[:9].any() and want.fault[9]
    assert np.array_equal(got.fault, want.fault)
    assert np.array_equal(got.u, want.u)


def test_spikes_are_measured_from_raw_readings_with_large_offsets() -> None:
    """Raw readings sit on the accelerometers' offsets (here ±2 m/s²): the spike check
    compares differences of readings, so a steady reading far from 0 is healthy."""
    design = DESIGNS["long-recover"]  # spike threshold 1 m/s², below twice the offsets
    m = readings(500, 31)
    m[:, 0] = 0.02 * np.sin(7e-3 * np.arange(500))  # a smooth encoder: no velocity jumps
    m[:, 1] += 2.0
    m[:, 2] -= 2.0
    offsets = np.array([2.3, -2.2])
    want = python(design, m, offsets)
    got = emulate(design, DOUBLE, rows(m), offsets)
    assert not want.fault[:30].any()
    assert np.array_equal(got.fault, want.fault)
    assert np.array_equal(got.u, want.u, equal_nan=True)

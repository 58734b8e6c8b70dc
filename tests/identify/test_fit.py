"""Stage 4 of the identification (:mod:`scanvib.identify.fit`) and its covariance helpers.

The projection of the Kaufman Jacobian (:func:`scanvib.identify.base.gram_solve`)
is checked against numpy's pseudo-inverse on full-rank and singular segments,
and the Satterthwaite degrees of freedom against the moments of simulated sums.
The rig of draw 22 of ``bench/identify_coverage.py`` (seed 2024) is the
regression case of a segment whose states move a single residual row: its
singular Gram matrix used to turn the Jacobian into NaN, and ``identify``
failed with scipy's "array must not contain infs or NaNs". The head gain's
sensitivity to the drive accelerometer's scale is checked against a finite
difference of a linear least-squares refit.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from scipy import stats

from scanvib.config.params import PRESETS
from scanvib.identify.base import Z95, Calibration, gram_solve, satterthwaite_dof
from scanvib.identify.covariance import drive_scale_sensitivity
from scanvib.identify.fit import VEL_STRIDE
from scanvib.identify.logs import log_from_samples
from scanvib.identify.pipeline import Identification, identify
from scanvib.identify.testplan import make_plan, shortest_duration
from scanvib.sim.openloop import play

#: Draw 22 of bench/identify_coverage.py --seed 2024 --draws 60 --duration 20.
PLANT = {"ks_ms": 1203.063660549473, "cs_ms": 6.6026267834765235, "d": 1.3570899981114755,
         "bt_mt": 1.1702330653916946, "ct_mt": 1.6279337219678776}  # fmt: skip
GUESS = (1.0460041069059307, 1.1451262004026823)
SENSOR_SEED = 1022


def _columns(rng: np.random.Generator, rank: int, rows: int) -> np.ndarray:
    """A segment's two state columns of the given rank."""
    if rank == 2:
        return rng.normal(size=(rows, 2))
    if rank == 1:
        s = np.zeros((rows, 2))
        s[rng.integers(rows)] = rng.normal(size=2)  # the states move one row only
        return s
    return np.zeros((rows, 2))


@pytest.mark.parametrize("rank", [2, 1, 0])
def test_gram_solve_projects_like_the_pseudo_inverse(rank: int) -> None:
    rng = np.random.default_rng(rank)
    blocks = [_columns(rng, rank, 7) for _ in range(5)]
    blocks[2] = np.outer(rng.normal(size=7), [1.0, -3.0])  # collinear columns, also rank 1
    if rank == 0:
        blocks[2] = np.zeros((7, 2))
    x = [rng.normal(size=7) for _ in blocks]
    gram = [np.array([s[:, 0] @ s[:, 0] for s in blocks]),
            np.array([s[:, 0] @ s[:, 1] for s in blocks]),
            np.array([s[:, 1] @ s[:, 1] for s in blocks])]  # fmt: skip
    g1 = np.array([s[:, 0] @ v for s, v in zip(blocks, x, strict=True)])
    g2 = np.array([s[:, 1] @ v for s, v in zip(blocks, x, strict=True)])
    c1, c2 = gram_solve(*gram, g1, g2)
    assert np.all(np.isfinite(c1)) and np.all(np.isfinite(c2))
    for n, (s, v) in enumerate(zip(blocks, x, strict=True)):
        expected, *_ = np.linalg.lstsq(s, v, rcond=None)  # minimum-norm solution
        np.testing.assert_allclose([c1[n], c2[n]], expected, rtol=1e-9, atol=1e-12)
        # what the Jacobian keeps is orthogonal to the states' columns
        kept = v - s @ np.array([c1[n], c2[n]])
        np.testing.assert_allclose(s.T @ kept, 0.0, atol=1e-9 * (1.0 + np.abs(s).sum()))


@pytest.mark.parametrize("weights", [[1.0] * 8, [3.0, 1.0, 0.5, 0.5, 0.2], [10.0, 1.0, 1.0]])
def test_satterthwaite_dof_matches_the_moments_of_the_variance(weights: list[float]) -> None:
    """ν from the mean and variance of Σ ψ_c² z_c² (z normal) as a scaled χ²_ν: 2·mean²/var."""
    psi = np.array(weights)
    rng = np.random.default_rng(3)
    total = (rng.standard_normal((200_000, psi.size)) ** 2) @ psi**2
    nu_mc = 2.0 * total.mean() ** 2 / total.var()
    # the Monte Carlo ν has a relative standard error below 1 % at this size
    assert satterthwaite_dof(psi) == pytest.approx(nu_mc, rel=0.03)
    assert satterthwaite_dof(np.zeros(3)) == np.inf


@pytest.fixture(scope="module")
def draw22() -> tuple:
    """The log of draw 22 and the rig that made it (as bench/identify_coverage.py builds it)."""
    base = PRESETS["mems"]
    rough = base.with_values("plant", bt_mt=PLANT["bt_mt"] * GUESS[0],
                             ct_mt=PLANT["ct_mt"] * GUESS[1])  # fmt: skip
    limits = {"u_max": 3.0 / rough.plant.bt_mt, "speed_max": 0.1}
    plan = make_plan(rough, duration=max(20.0, shortest_duration(rough, **limits)), **limits)
    rig = base.with_values("plant", **PLANT).with_values("sensors", seed=SENSOR_SEED)
    return log_from_samples(play(rig, plan.t, plan.u).samples), rig


@pytest.fixture(scope="module")
def found22(draw22: tuple) -> Identification:
    return identify([draw22[0]], PRESETS["mems"])


def test_draw_22_identifies_within_its_intervals(draw22: tuple, found22: Identification) -> None:
    rig = draw22[1]
    # each interval holds the truth when widened from 95 % to the 1 - 1e-4 level
    widen = float(stats.norm.ppf(1.0 - 0.5e-4)) / Z95
    for name, est in found22.estimates.items():
        assert np.isfinite(est.value) and np.isfinite(est.half_width)
        assert abs(est.value - PLANT[name]) <= widen * est.half_width, (name, est)
    gain = found22.fit.gain
    assert abs(gain.value - (1.0 + rig.sensors.head_acc_scale)) <= widen * gain.half_width


def test_gain_half_width_adds_the_drive_scale_term(found22: Identification) -> None:
    fit, cal = found22.fit, found22.drive.calibrations[0]
    (sensitivity,) = fit.drive_scale_sensitivity
    assert 1.0 <= fit.gain_dof <= fit.clusters
    assert fit.gain.half_width == pytest.approx(
        float(np.hypot(fit.gain_fit_half_width, Z95 * sensitivity * cal.drive_scale_se))
    )


def test_drive_scale_sensitivity_matches_refitting_a_linear_model() -> None:
    """On a model linear in y the sensitivity is exact: compare with lstsq on moved data."""
    rng = np.random.default_rng(5)
    n, n_y, sig_rel, sig_vel = 60, 3, 0.2, 0.05
    drive_acc = rng.normal(size=n) + 0.3
    head = rng.normal(size=n)
    x_rel, x_vel = rng.normal(size=(n, n_y)), rng.normal(size=(n, n_y))
    rel, vrows = np.arange(n), np.arange(0, n, VEL_STRIDE)
    vel = rng.normal(size=vrows.size)
    scale = np.array([2.0, 0.5, 3.0])
    cal = Calibration(drive_offset=0.3, head_offset=0.0, drive_scale=0.03, standstill=0)

    def solve(s: float) -> np.ndarray:  # natural-unit least squares on the moved data
        measured = head - (drive_acc - cal.drive_offset) / (1.0 + s)
        rows = np.vstack([x_rel / sig_rel, x_vel[vrows] / sig_vel])
        rhs = np.concatenate([measured / sig_rel, vel / sig_vel])
        return np.linalg.lstsq(rows, rhs, rcond=None)[0]

    J = -np.vstack([x_rel / sig_rel, x_vel[vrows] / sig_vel]) * scale  # scaled units
    problem = SimpleNamespace(
        preps=[SimpleNamespace(log=SimpleNamespace(drive_acc=drive_acc))],
        rows=[(rel, vrows, None, None)], sigma_rel=sig_rel, scale=scale, n_y=n_y,
    )  # fmt: skip
    got = drive_scale_sensitivity(problem, J, np.linalg.inv(J.T @ J), [cal])[:, 0]
    h = 1e-6
    expected = (solve(cal.drive_scale + h) - solve(cal.drive_scale - h)) / (2 * h)
    np.testing.assert_allclose(got, expected, rtol=1e-6)

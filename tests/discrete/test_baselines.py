"""Baselines: PI speed loop, notch and shaped reference on the same kernel."""

from __future__ import annotations

import numpy as np
import pytest

from scanvib.config.params import Config
from scanvib.discrete.baselines import mode, pi_design, pi_gains, pi_matrices, shaped_command
from scanvib.discrete.sampled import CU, M_VEL
from scanvib.discrete.shapers import design as shaper
from scanvib.model.linear import transfer
from scanvib.rig.scan import speed_command
from scanvib.sim.hybrid import run_design
from scanvib.sim.metrics import compute_metrics


@pytest.fixture
def sampled(paper: Config) -> Config:
    return paper.with_values("controller", sample_rate=1000.0, alpha=0.0)


def test_pi_rule_places_both_poles_at_minus_omega_c(paper: Config) -> None:
    kp, ki = pi_gains(paper, bandwidth=9.0)
    a, b = paper.plant.ct_mt, paper.plant.bt_mt
    # Closed loop of b/(s + a) with K_p + K_i/s: s² + (a + b K_p) s + b K_i.
    assert np.roots([1.0, a + b * kp, b * ki]) == pytest.approx([-9.0, -9.0], abs=1e-6)


@pytest.mark.parametrize("linear", [True, False])
@pytest.mark.parametrize("notch", [False, True])
def test_pi_reaches_the_speed_without_steady_state_error(
    sampled: Config, linear: bool, notch: bool
) -> None:
    config = sampled.with_values("plant", linear=linear)
    config = config.with_values("simulation", duration=10.0, save_every=10)
    design = pi_design(config, notch=notch)
    r = run_design(config, design, speed_command(config, 1000.0, 10_000))
    m = compute_metrics(r)
    assert abs(m["speed_error_final"]) < 1e-6 * config.reference.speed


def test_notch_removes_the_spring_mode_from_the_speed_error(paper: Config) -> None:
    A, B, Cu, Du = pi_matrices(paper, notch=True)
    A0, B0, Cu0, Du0 = pi_matrices(paper, notch=False)
    f, zeta = mode(paper)
    w = np.array([2 * np.pi * f, 0.1])
    col = [M_VEL]
    with_notch = transfer(A, B[:, col], Cu[None, :], Du[col][0], w)
    plain = transfer(A0, B0[:, col], Cu0[None, :], Du0[col][0], w)
    # At ω_n the notch passes the proportional path by ζ_z/ζ_p; far below it, nothing changes.
    assert abs(with_notch[0] / plain[0]) < 2 * zeta / 0.5 + 0.01
    assert abs(with_notch[1] / plain[1]) == pytest.approx(1.0, rel=1e-3)


def test_integrator_sits_in_the_u_slot(paper: Config) -> None:
    _, _, Cu, _ = pi_matrices(paper)
    assert Cu[CU] == 1.0


def test_shaped_command_delays_but_keeps_the_speed(sampled: Config) -> None:
    f, zeta = mode(sampled)
    zvd = shaper("zvd", f, zeta)
    command = speed_command(sampled, 1000.0, 3000)
    shaped = shaped_command(command, zvd, 1e-3)
    assert shaped[-1] == pytest.approx(command[-1])
    assert np.sum(command - shaped) * 1e-3 == pytest.approx(0.05 * zvd.centroid, rel=1e-6)

"""The simulator against independent solutions.

The linear closed loop (dead zone off) is written out here by hand from
docs/model.md (Eqs. 1, 2, 5, 10-12, 17), not taken from the package, and solved
exactly with the matrix exponential.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from hand_loop import linear_closed_loop
from scanvib.config.params import Config
from scanvib.errors import SimulationError
from scanvib.sim.simulate import simulate


def exact(config: Config, t: np.ndarray) -> np.ndarray:
    """x̃_s(t) from the matrix exponential, zero initial state."""
    M = linear_closed_loop(config)
    y0 = np.zeros(10)
    y0[9] = config.reference.speed
    return np.array([(expm(M * ti) @ y0)[2] for ti in t])


@pytest.mark.parametrize("alpha", [0.0, 60.0])
@pytest.mark.parametrize("solver", ["rk4", "reference"])
def test_linear_loop_matches_matrix_exponential(paper: Config, alpha: float, solver: str) -> None:
    config = paper.with_values("plant", linear=True).with_values("controller", alpha=alpha)
    config = config.with_values("simulation", duration=1.5, save_every=20, solver=solver)
    result = simulate(config)
    xs = exact(config, result.t)
    assert np.max(np.abs(result["rel_pos"] - xs)) <= 1e-6 * np.max(np.abs(xs))


def test_rk4_converges_with_order_four(paper: Config) -> None:
    config = paper.with_values("plant", linear=True)
    t_end = 1.0
    xs_exact = exact(config, np.array([t_end]))[0]
    errors = []
    # Steps that divide t_end exactly, the largest just inside RK4's stability limit (7.56 ms
    # for this loop), the finest 7.8e-4 s: its error (7e-18 m) stays well above the rounding
    # floor of the run (about 1e-18 m here, where 5e-4 s reached it and read as order 3.5).
    steps = [6.25e-3, 3.125e-3, 1.5625e-3, 7.8125e-4]
    for dt in steps:
        c = config.with_values(
            "simulation", duration=t_end, dt=dt, save_every=10_000, window_start=0.0
        )
        errors.append(abs(simulate(c)["rel_pos"][-1] - xs_exact))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 3.7) & (orders < 4.3)), orders


@pytest.mark.parametrize(
    "controller",
    [{"beta": 5.0}, {"beta": 10.0}, {"beta": 160.0}, {"kind": "passive"}],
    ids=["beta5", "beta10", "beta160", "passive"],
)
def test_kernel_agrees_with_reference_solver_on_paper_runs(paper: Config, controller: dict) -> None:
    """The default step meets the 1e-4-of-peak accuracy target on every Section 4 run.

    The dead zone's kinks lower RK4's order on the nonlinear plant (the passive
    run, which crosses them twice per cycle, is the hardest), so the default
    step is set by this test, not by the linear order-4 result.
    """
    config = paper.with_values("controller", **controller)
    fast = simulate(config)
    ref = simulate(config.with_values("simulation", solver="reference"))
    peak = np.max(np.abs(ref["rel_pos"]))
    assert np.max(np.abs(fast["rel_pos"] - ref["rel_pos"])) <= 1e-4 * peak
    for column in ("drive_vel", "rel_acc", "u", "err_vel"):
        scale = np.max(np.abs(ref[column]))
        assert np.max(np.abs(fast[column] - ref[column])) <= 1e-3 * scale, column


def test_output_columns_are_consistent(paper: Config) -> None:
    r = simulate(paper.with_values("simulation", save_every=7))
    assert r.t[-1] == pytest.approx(paper.simulation.duration)
    assert np.all(np.diff(r.t) > 0)
    # drive_acc is Eq. (1), rel_acc is Eq. (2) with the dead zone of Eq. (3).
    p = paper.plant
    assert np.allclose(r["drive_acc"], -p.ct_mt * r["drive_vel"] + p.bt_mt * r["u"])
    g = -p.cs_ms * r["rel_vel"] - p.ks_ms * r["rel_pos"]
    f = np.sign(g) * np.maximum(np.abs(g) - p.d, 0.0)
    assert np.allclose(r["rel_acc"], f - r["drive_acc"], atol=1e-12)
    # Numerical derivative of the drive position is the drive velocity.
    dv = np.gradient(r["drive_pos"], r.t)
    assert np.max(np.abs(dv - r["drive_vel"])[5:-5]) < 1e-4


def test_divergence_names_the_time(paper: Config) -> None:
    free = simulate(paper.with_values("controller", kind="passive", passive_input=29.2))
    bound = 40.0  # u = 29.2 stays below; the drive position passes 40 m late in the run
    t_cross = free.t[np.argmax(np.abs(free["drive_pos"]) > bound)]
    with pytest.raises(SimulationError, match=r"diverged at t = ([0-9.]+) s") as info:
        simulate(
            paper.with_values("controller", kind="passive", passive_input=29.2).with_values(
                "simulation", divergence_bound=bound
            )
        )
    named = float(str(info.value).split("t = ")[1].split(" s")[0])
    assert named == pytest.approx(t_cross, abs=paper.simulation.dt * 1.01)

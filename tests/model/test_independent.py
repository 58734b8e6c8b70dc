"""The continuous closed loop against an independent formulation in python-control.

The golden files of ``tests/data`` come from scanvib's own right-hand side
(:func:`scanvib.model.loop.rhs`) integrated by DOP853, so they check the
integrator, not the equations (issue 15, point 5). Here the loop is written
again, from ``docs/model.md`` alone, as python-control systems, without
importing any of scanvib's model code (only the configuration dataclasses, for
the parameter values):

* the plant of Eqs. (1)-(3): ``plant.linear = true`` as a
  :class:`control.StateSpace` (Eqs. 4-5), the dead zone of Eq. (3) as a
  :func:`control.nlsys` with the dead zone written out here;
* the speed reference of Eq. (10), a :class:`control.StateSpace` driven by the
  step V_d;
* the estimator of Eq. (11) and the controller of Eq. (17), with the error
  signals of Eqs. (9), (12), a :class:`control.StateSpace` with no
  feedthrough (the doc: "There is no direct feedthrough from the measurements
  to u");

interconnected by signal name with :func:`control.interconnect` and simulated
by :func:`control.input_output_response` (SciPy ``solve_ivp``, Radau, rtol
1e-10, atol 1e-12) on the 5 ms output grid of the scanvib run, computed in the
test (about 6 s), so no golden file is needed.

Tolerances (all as a fraction of each column's peak)
----------------------------------------------------
* The reference itself: on the linear plant the loop is LTI with a constant
  input, so its exact solution is a matrix exponential
  (:func:`control.forced_response`); Radau must match it to 1e-8
  (measured 2.2e-10). DOP853 at the same rtol/atol does not (2.6e-5: it takes
  long steps on the smooth tail), which is why Radau is used.
* The compiled RK4 kernel on the linear plant: RK4's global error on a mode of
  pole λ is about (|λ|h)⁴/120 of that mode; with the fastest pole −368 rad/s
  (``docs/model.md``, section 7) and h = 0.1 ms that is 1.5e-8, bound 1e-7
  (measured 3.9e-9). The error must also fall as h⁴: doubling h multiplies it
  by 2⁴ = 16 (measured 16.6; asserted within 2^3.5 … 2^4.5).
* The kernel on the dead-zone plant: a step that straddles an edge of the dead
  zone integrates a right-hand side whose slope jumps, so RK4 loses its order
  there; the bound is 1e-5, the simulator's target for x̃_s in
  ``tests/test_golden.py`` (measured 5.2e-6). That this is integrator error and
  not a modelling difference is asserted: halving the step shrinks it at least
  4-fold (measured 11-fold); a model error would not shrink.
* The golden file ``paper_beta160.csv`` against the independent run on its
  50 ms grid: 1e-7 (measured 1.9e-8).
* A model 0.1 % off (α × 1.001) misses the kernel by 7e-4, 7000 times the
  linear bound: the comparison can fail.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import control
import numpy as np
import pytest

from scanvib.config.params import PRESETS, Config
from scanvib.sim.simulate import simulate

#: Columns compared, in the names of the scanvib output (docs/model.md, section 1).
COLUMNS = ("drive_pos", "drive_vel", "drive_acc", "rel_pos", "rel_vel", "rel_acc", "u",
           "ref_vel", "ref_acc", "err_vel", "err_acc")  # fmt: skip
#: Tolerances of the reference's solver (Radau; module docstring).
METHOD, RTOL, ATOL = "Radau", 1e-10, 1e-12
#: Allowed errors, as fractions of each column's peak (module docstring).
TOL_EXACT, TOL_LINEAR, TOL_DEADZONE, TOL_GOLDEN = 1e-8, 1e-7, 1e-5, 1e-7
#: Output grid: every 50 steps of 0.1 ms (5 ms) over the paper's 3 s.
SAVE_EVERY = 50
#: The golden file checked here, and its config (tests/data/README.md).
GOLDEN = Path(__file__).parents[1] / "data" / "paper_beta160.csv"


def reference_filter(config: Config) -> control.StateSpace:
    """Eq. (10): v̈_td = ω²(V_d − v_td) − 2ξω v̇_td, input ``V_d``, outputs v_td, v̇_td."""
    w, xi = config.reference.omega, config.reference.xi
    return control.ss(
        [[0.0, 1.0], [-w * w, -2.0 * xi * w]], [[0.0], [w * w]], np.eye(2), np.zeros((2, 1)),
        inputs=["V_d"], outputs=["v_td", "a_td"], states=["v_td", "a_td"], name="reference",
    )  # fmt: skip


def controller(config: Config, alpha_scale: float = 1.0) -> control.StateSpace:
    """Eqs. (9), (11), (12), (17) in the doc's words, states [q₁, q₂, u_c], output u = u_c.

    q̇₁ = x̃̈_s − q₁/T,  q̇₂ = (q₁ − q₂)/T,
    x̃̇_t = ẋ_t − αT q₂ − v_td,  x̃̈_t = ẍ_t − α(q₁ − q₂) − v̇_td,
    u̇_c = −β u_c − (m_t/b_t)(β² x̃̇_t + 2β x̃̈_t).

    Inputs [ẋ_t, ẍ_t, x̃̈_s, v_td, v̇_td]; outputs [u, x̃̇_t, x̃̈_t]. ``alpha_scale``
    only serves the test that a wrong model is detected.
    """
    c = config.controller
    a, b, T = c.alpha * alpha_scale, c.beta, c.T
    g = 1.0 / config.plant.bt_mt  # m_t/b_t
    # err = E_x·[q1, q2, u_c] + E_u·[vel, acc, rel_acc, v_td, a_td]
    e_x = np.array([[0.0, -a * T, 0.0], [-a, a, 0.0]])
    e_u = np.array([[1.0, 0.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, 0.0, -1.0]])
    k = -g * np.array([b * b, 2.0 * b])  # u̇_c = −β u_c + k·err
    A = np.array([[-1.0 / T, 0.0, 0.0], [1.0 / T, -1.0 / T, 0.0], [0.0, 0.0, -b]])
    A[2] += k @ e_x
    B = np.zeros((3, 5))
    B[0, 2] = 1.0  # x̃̈_s drives q₁
    B[2] += k @ e_u
    C = np.vstack([[0.0, 0.0, 1.0], e_x])
    D = np.vstack([np.zeros(5), e_u])
    return control.ss(
        A, B, C, D, inputs=["vel", "acc", "rel_acc", "v_td", "a_td"],
        outputs=["u", "err_vel", "err_acc"], states=["q1", "q2", "u_c"], name="controller",
    )  # fmt: skip


PLANT_IO: dict[str, Any] = {
    "inputs": ["u"],
    "outputs": ["pos", "vel", "acc", "rel_pos", "rel_vel", "rel_acc"],
    "states": ["pos", "vel", "rel_pos", "rel_vel"],
    "name": "plant",
}


def linear_plant(config: Config) -> control.StateSpace:
    """Eqs. (4)-(5) with δ = 0: ẍ_t = −(c_t/m_t)ẋ_t + (b_t/m_t)u, x̃̈_s = g − ẍ_t."""
    p = config.plant
    ct, bt, ks, cs = p.ct_mt, p.bt_mt, p.ks_ms, p.cs_ms
    drive = np.array([0.0, -ct, 0.0, 0.0])  # ẍ_t from the state (plus bt·u)
    spring = np.array([0.0, 0.0, -ks, -cs])  # g from the state
    A = np.array([[0.0, 1.0, 0.0, 0.0], drive, [0.0, 0.0, 0.0, 1.0], spring - drive])
    B = np.array([[0.0], [bt], [0.0], [-bt]])
    C = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], drive, [0, 0, 1.0, 0], [0, 0, 0, 1.0],
                  spring - drive])  # fmt: skip
    D = np.array([[0.0], [0.0], [bt], [0.0], [0.0], [-bt]])
    return control.ss(A, B, C, D, **PLANT_IO)


def deadzone_plant(config: Config) -> control.NonlinearIOSystem:
    """Eqs. (1)-(3): the head's own acceleration is the dead zone of g, half width d."""
    p = config.plant
    ct, bt, ks, cs, d = p.ct_mt, p.bt_mt, p.ks_ms, p.cs_ms, p.d

    def accelerations(x: np.ndarray, u: np.ndarray) -> tuple[float, float]:
        acc = -ct * x[1] + bt * u[0]  # Eq. (1)
        g = -cs * x[3] - ks * x[2]
        f = g - d if g > d else (g + d if g < -d else 0.0)  # Eq. (3)
        return acc, f - acc  # Eq. (2)

    def update(t: float, x: np.ndarray, u: np.ndarray, params: Any) -> np.ndarray:
        acc, rel = accelerations(x, u)
        return np.array([x[1], acc, x[3], rel])

    def output(t: float, x: np.ndarray, u: np.ndarray, params: Any) -> np.ndarray:
        acc, rel = accelerations(x, u)
        return np.array([x[0], x[1], acc, x[2], x[3], rel])

    return control.nlsys(update, output, **PLANT_IO)


def closed_loop(config: Config, alpha_scale: float = 1.0) -> control.InputOutputSystem:
    """Plant + Eq. (17) controller + Eq. (10) reference, connected by signal name."""
    plant = linear_plant(config) if config.plant.linear else deadzone_plant(config)
    return control.interconnect(
        [plant, controller(config, alpha_scale), reference_filter(config)],
        inplist=["reference.V_d"], inputs=["V_d"],
        outlist=["plant.pos", "plant.vel", "plant.acc", "plant.rel_pos", "plant.rel_vel",
                 "plant.rel_acc", "controller.u", "reference.v_td", "reference.a_td",
                 "controller.err_vel", "controller.err_acc"],
        outputs=list(COLUMNS), name="loop",
    )  # fmt: skip


def independent_run(config: Config, t: np.ndarray, alpha_scale: float = 1.0) -> np.ndarray:
    """The columns :data:`COLUMNS` of the python-control loop on the grid ``t``, shape (len(t), 11).

    All states start at zero (docs/model.md, section 6); V_d is a step at t = 0.
    """
    loop = closed_loop(config, alpha_scale)
    response = control.input_output_response(
        loop, t, np.full(t.size, config.reference.speed), 0.0,
        solve_ivp_method=METHOD, solve_ivp_kwargs={"rtol": RTOL, "atol": ATOL},
    )  # fmt: skip
    assert response.success, response.message
    return np.asarray(response.outputs).T


def kernel_run(config: Config, dt: float = 1e-4) -> tuple[np.ndarray, np.ndarray]:
    """(t, columns) of scanvib's compiled RK4 run of ``config`` at step ``dt``, every 5 ms."""
    run = config.with_values("simulation", dt=dt, save_every=round(5e-3 / dt))
    result = simulate(run)
    return result.t, np.column_stack([result[c] for c in COLUMNS])


def relative_errors(ours: np.ndarray, theirs: np.ndarray) -> dict[str, float]:
    """max |ours − theirs| / max |theirs|, per column."""
    peak = np.max(np.abs(theirs), axis=0)
    error = np.max(np.abs(ours - theirs), axis=0)
    return {c: float(e / p) for c, e, p in zip(COLUMNS, error, peak, strict=True)}


def worst(ours: np.ndarray, theirs: np.ndarray) -> float:
    """The largest of :func:`relative_errors`."""
    return max(relative_errors(ours, theirs).values())


LINEAR = PRESETS["paper"].with_values("plant", linear=True)
DEADZONE = PRESETS["paper"]  # Section 4, β = 160: the config of paper_beta160.csv


@pytest.fixture(scope="module")
def grid() -> np.ndarray:
    """The 5 ms output grid of the kernel's 3 s runs."""
    t, _ = kernel_run(LINEAR)
    return t


@pytest.fixture(scope="module")
def linear_reference(grid: np.ndarray) -> np.ndarray:
    return independent_run(LINEAR, grid)


@pytest.fixture(scope="module")
def deadzone_reference(grid: np.ndarray) -> np.ndarray:
    return independent_run(DEADZONE, grid)


def test_the_grid_is_the_papers_3_s_every_5_ms(grid: np.ndarray) -> None:
    assert grid.size == 601 and grid[-1] == pytest.approx(3.0, abs=1e-12)
    assert np.allclose(np.diff(grid), 5e-3, atol=1e-12)


def test_the_reference_is_exact_on_the_linear_plant(
    grid: np.ndarray, linear_reference: np.ndarray
) -> None:
    loop = closed_loop(LINEAR)
    assert isinstance(loop, control.StateSpace)  # LTI: exact by the matrix exponential
    exact = control.forced_response(loop, grid, np.full(grid.size, LINEAR.reference.speed))
    assert worst(linear_reference, np.asarray(exact.outputs).T) <= TOL_EXACT


def test_the_kernel_matches_the_linear_loop_with_rk4s_order(linear_reference: np.ndarray) -> None:
    _, fine = kernel_run(LINEAR, 1e-4)
    _, coarse = kernel_run(LINEAR, 2e-4)
    error, error_2h = worst(fine, linear_reference), worst(coarse, linear_reference)
    print(f"linear: {error:.2e} at 0.1 ms, {error_2h:.2e} at 0.2 ms")
    assert error <= TOL_LINEAR
    assert 2.0**3.5 <= error_2h / error <= 2.0**4.5


def test_the_kernel_matches_the_dead_zone_loop(deadzone_reference: np.ndarray) -> None:
    _, ours = kernel_run(DEADZONE, 1e-4)
    _, finer = kernel_run(DEADZONE, 5e-5)
    errors = relative_errors(ours, deadzone_reference)
    print("dead zone:", {c: f"{e:.1e}" for c, e in errors.items()})
    assert max(errors.values()) <= TOL_DEADZONE, errors
    assert worst(finer, deadzone_reference) <= max(errors.values()) / 4.0


def test_the_golden_file_matches_the_independent_loop(
    grid: np.ndarray, deadzone_reference: np.ndarray
) -> None:
    golden = np.genfromtxt(GOLDEN, delimiter=",", names=True)
    every = round(float(golden["t"][1] - golden["t"][0]) / 5e-3)
    theirs = deadzone_reference[::every]
    assert np.allclose(golden["t"], grid[::every], atol=1e-12)
    for column in golden.dtype.names[1:]:
        reference = theirs[:, COLUMNS.index(column)]
        error = np.max(np.abs(golden[column] - reference)) / np.max(np.abs(reference))
        assert error <= TOL_GOLDEN, (column, error)


def test_the_runs_are_not_trivial(grid: np.ndarray, linear_reference: np.ndarray) -> None:
    # The comparison means something only if every column moves: check the
    # independent run against the doc's closed forms.
    ref, v_d = LINEAR.reference, LINEAR.reference.speed
    w = ref.omega
    closed = v_d * (1.0 - (1.0 + w * grid) * np.exp(-w * grid))  # Eq. (10), ξ = 1
    assert ref.xi == 1.0
    assert np.max(np.abs(linear_reference[:, COLUMNS.index("ref_vel")] - closed)) < 1e-9 * v_d
    peak_acc = np.max(linear_reference[:, COLUMNS.index("ref_acc")])
    assert peak_acc == pytest.approx(v_d * w / math.e, rel=1e-3)  # at t = 1/ω, on a 5 ms grid
    assert np.all(np.max(np.abs(linear_reference), axis=0) > 0.0)
    # Steady state of Eq. (17) without integral action (docs/model.md, section 9).
    ct, beta = LINEAR.plant.ct_mt, LINEAR.controller.beta
    final = linear_reference[-1, COLUMNS.index("drive_vel")] - v_d
    assert final == pytest.approx(-ct / (beta + ct) * v_d, rel=1e-2)


def test_a_model_off_by_a_tenth_of_a_percent_is_detected(grid: np.ndarray) -> None:
    _, ours = kernel_run(LINEAR)
    wrong = independent_run(LINEAR, grid, alpha_scale=1.001)
    assert worst(ours, wrong) > 1000.0 * TOL_LINEAR


def test_scanvib_reference_solver_is_as_accurate_as_its_rtol(linear_reference: np.ndarray) -> None:
    run = LINEAR.with_values("simulation", solver="reference", save_every=SAVE_EVERY)
    result = simulate(run.with_values("simulation", reference_rtol=RTOL))
    ours = np.column_stack([result[c] for c in COLUMNS])
    assert worst(ours, linear_reference) <= TOL_LINEAR

"""Stability maps: validated grids, map values and what a simulation does at map points."""

from __future__ import annotations

import numpy as np
import pytest

from hand_loop import LOOP, linear_closed_loop
from scanvib.analysis.maps import (
    grid_from_values,
    make_grid,
    stability_boundary,
    stability_map,
)
from scanvib.cli.parsing import parse_map_grid
from scanvib.config.params import Config
from scanvib.errors import ParameterError, SimulationError
from scanvib.model.linear import closed_loop_model
from scanvib.sim.simulate import simulate

PAPER = Config()


def hand_max_real(config: Config) -> float:
    """Largest real part of the closed-loop poles of the hand-written loop, 1/s."""
    M = linear_closed_loop(config)
    assert not M[LOOP.stop :, LOOP].any() and not M[:, 0].any()  # the block structure
    return float(np.max(np.linalg.eigvals(M[LOOP, LOOP]).real))


@pytest.mark.parametrize(
    ("name", "text", "words"),
    [
        ("T", "-0.1:1:3", ["controller.T", "-0.1", "> 0"]),
        ("T", "0:1:3", ["controller.T", "0.0", "> 0"]),
        ("alpha", "1:0:3", ["alpha grid 1:0", "reversed", "start < stop"]),
        ("alpha", "0:1:0", ["alpha grid count", "'0'", "from 1 to"]),
        ("alpha", "nan:1:3", ["controller.alpha", "nan", ">= 0"]),
        ("beta", "1:nan:3", ["controller.beta", "nan", "> 0"]),
        ("beta", "1:2:x", ["beta grid count", "'x'"]),
        ("beta", "1:2:2.5", ["beta grid count", "2.5"]),
        ("T", "0.1:0.1:4", ["reversed or empty"]),
        ("alpha", "0:10:5:log", ["log grid", "> 0"]),
        ("alpha", "0:10", ["start:stop:count"]),
        ("gamma", "0:10:3", ["grid name 'gamma'", "alpha, T, beta"]),
    ],
)
def test_bad_grids_give_one_line_errors_naming_field_value_and_range(
    name: str, text: str, words: list[str]
) -> None:
    with pytest.raises(ParameterError) as info:
        parse_map_grid(name, text)
    msg = str(info.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg


def test_grid_values() -> None:
    np.testing.assert_allclose(parse_map_grid("alpha", "0:100:5").values, [0, 25, 50, 75, 100])
    g = parse_map_grid("T", "0.01:1:3:log")
    assert g.log
    np.testing.assert_allclose(g.values, [0.01, 0.1, 1.0])
    assert make_grid("beta", 160, 160, 1).values.tolist() == [160.0]
    with pytest.raises(ParameterError, match="strictly increasing"):
        grid_from_values("alpha", [1.0, 1.0])
    with pytest.raises(ParameterError, match="0 values"):
        grid_from_values("T", [])
    with pytest.raises(ParameterError, match=r"controller\.T"):
        grid_from_values("T", [0.1, -0.2])


def test_map_values_are_the_pole_maxima_at_each_point() -> None:
    x, y = parse_map_grid("alpha", "0:600:4"), parse_map_grid("T", "0.01:0.3:3:log")
    m = stability_map(PAPER, x, y)
    assert m.max_real.shape == (3, 4)
    for j, T in enumerate(y.values):
        for i, a in enumerate(x.values):
            A = closed_loop_model(PAPER.with_values("controller", alpha=a, T=T)).A
            assert m.max_real[j, i] == pytest.approx(np.max(np.linalg.eigvals(A).real), rel=1e-12)
    assert m.design == (60.0, 0.1)
    # The design point against the loop written out by hand from docs/model.md.
    assert m.design_max_real == pytest.approx(hand_max_real(PAPER), rel=1e-9)
    assert m.stable.any() and not m.stable.all()
    with pytest.raises(ParameterError, match="both"):
        stability_map(PAPER, x, x)


def test_design_point_is_the_hand_written_loop_and_its_dominant_pole() -> None:
    """−7.061 1/s at (α, T, β) = (60, 0.1, 160): the six loop poles of the hand-written
    matrix; the other four eigenvalues are x_t's and V_d's zeros and the reference filter's
    double pole at −ξω (Eq. 10, ξ = 1, ω = 11 rad/s)."""
    M = linear_closed_loop(PAPER)
    everything = np.sort_complex(np.linalg.eigvals(M))
    loop = np.linalg.eigvals(M[LOOP, LOOP])
    w = PAPER.reference.omega
    others = np.array([0.0, 0.0, -w, -w])
    # (a double pole comes out split by about √eps·ω)
    np.testing.assert_allclose(
        everything, np.sort_complex(np.concatenate([loop, others])), rtol=0, atol=1e-6 * w
    )
    m = stability_map(PAPER, make_grid("alpha", 60, 60, 1), make_grid("T", 0.1, 0.1, 1))
    assert m.design_max_real == m.max_real[0, 0] == pytest.approx(hand_max_real(PAPER), rel=1e-9)
    assert m.design_max_real < 0.0  # the paper's design is stable
    # Off the design, the map follows the hand-written loop too (β is not on these axes).
    for alpha, T in ((0.0, 0.01), (400.0, 0.01), (600.0, 0.3)):
        c = PAPER.with_values("controller", alpha=alpha, T=T)
        one = stability_map(c, make_grid("alpha", alpha, alpha, 1), make_grid("T", T, T, 1))
        assert one.max_real[0, 0] == pytest.approx(hand_max_real(c), rel=1e-9, abs=1e-9)


def _linear(config: Config, duration: float, **sim: float) -> Config:
    return config.with_values("plant", linear=True).with_values(
        "simulation", duration=duration, window_start=0.0, **sim
    )


def _growth_rate(t: np.ndarray, x: np.ndarray, t0: float, t1: float, width: float) -> float:
    """Least-squares slope of log(peak |x| per window), in 1/s."""
    starts = np.arange(t0, t1 - width, width)
    peaks = [np.max(np.abs(x[(t >= a) & (t < a + width)])) for a in starts]
    return float(np.polyfit(starts, np.log(peaks), 1)[0])


def test_unstable_map_points_diverge_in_a_linear_simulation() -> None:
    grid_a, grid_t = parse_map_grid("alpha", "60:400:2"), parse_map_grid("T", "0.01:0.1:2:log")
    m = stability_map(PAPER, grid_a, grid_t)
    j, i = np.unravel_index(np.argmax(m.max_real), m.max_real.shape)
    assert m.max_real[j, i] > 1.0  # (α = 400, T = 0.01): clearly unstable
    design = PAPER.with_values("controller", alpha=grid_a.values[i], T=grid_t.values[j])
    # The simulator refuses it before it starts (its own pre-run check) ...
    with pytest.raises(SimulationError, match="unstable"):
        simulate(_linear(design, 10.0))
    # ... and, run anyway, it leaves the divergence bound ...
    with pytest.raises(SimulationError, match="diverged"):
        simulate(_linear(design, 10.0), check_loop=False)
    # ... and its envelope grows at the rate the map predicts.
    res = simulate(_linear(design, 5.0, divergence_bound=1e40), check_loop=False)
    rate = _growth_rate(res.t, res["rel_acc"], 1.0, 5.0, 0.25)
    assert rate == pytest.approx(m.max_real[j, i], rel=0.02)


def test_weakly_unstable_alpha_beta_point_grows_at_the_predicted_rate() -> None:
    m = stability_map(
        PAPER, parse_map_grid("alpha", "1000:1000:1"), parse_map_grid("beta", "160:160:1")
    )
    sigma = float(m.max_real[0, 0])
    assert 0.2 < sigma < 2.0
    res = simulate(  # an instability study: past the simulator's pre-run check
        _linear(PAPER.with_values("controller", alpha=1000.0), 12.0, divergence_bound=1e40),
        check_loop=False,
    )
    rate = _growth_rate(res.t, res["rel_acc"], 2.0, 12.0, 2 * np.pi / 7.5)
    assert rate == pytest.approx(sigma, rel=0.02)


def test_stable_map_point_converges_in_a_linear_simulation() -> None:
    m = stability_map(PAPER, parse_map_grid("alpha", "60:60:1"), parse_map_grid("T", "0.1:0.1:1"))
    assert m.max_real[0, 0] < 0
    res = simulate(_linear(PAPER, 4.0))
    t, acc = res.t, res["rel_acc"]
    late = np.max(np.abs(acc[t > 3.5]))
    assert late < 1e-6 * np.max(np.abs(acc))
    # The error signals die out at the rate of the dominant pole.
    rate = _growth_rate(t, res["err_acc"], 1.0, 3.0, 0.25)
    assert rate == pytest.approx(m.max_real[0, 0], rel=0.02)


def test_stability_boundary_of_the_paper_design() -> None:
    a_max = stability_boundary(PAPER, "alpha", 1.0, 1e4)
    assert a_max is not None
    from scanvib.analysis.stability import max_real_part

    def at(a: float) -> float:
        return max_real_part(PAPER.with_values("controller", alpha=a))

    assert at(a_max * (1 - 1e-6)) < 0.0 <= at(a_max)
    assert stability_boundary(PAPER, "beta", 1.0, 1e5) is None
    t_min = stability_boundary(PAPER, "T", -1.0, 1e-4)
    assert t_min is not None and t_min < PAPER.controller.T


@pytest.mark.parametrize(
    ("name", "text", "message"),
    [
        ("alpha", "0:1e300:5", "alpha grid stop = 1e+300 is out of range; allowed: <= 1e+09"),
        ("T", "1e-300:1:5:log", "T grid start = 1e-300 is out of range for a log grid"),
        ("beta", "1:1e10:4:log", "beta grid stop = 1e+10 is out of range"),
    ],
)
def test_grids_beyond_what_the_model_and_a_log_axis_hold_are_refused(
    name: str, text: str, message: str
) -> None:
    """Such grids used to end in an OverflowError inside numpy or matplotlib."""
    with pytest.raises(ParameterError, match=message.replace("+", r"\+")):
        parse_map_grid(name, text)
    with pytest.raises(ParameterError, match="out of range"):
        grid_from_values(name, [1.0, 1e12])


def test_widest_allowed_grid_maps_without_raw_warnings() -> None:
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = stability_map(
            PAPER, parse_map_grid("alpha", "0:1e9:3"), parse_map_grid("T", "1e-9:1e9:3:log")
        )
    assert m.max_real.shape == (3, 3)

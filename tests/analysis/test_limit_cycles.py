"""Limit-cycle prediction of the dead-zone loop, validated against long simulations.

The reference is the project's streaming detector (``limit_cycle``,
``limit_cycle_freq``, ``limit_cycle_amp`` of :mod:`scanvib.sim.metrics`) on runs
of the simulator, a code path independent of the predictor (which integrates
from its own seed and reads its own Poincaré section).

Tolerances: 1% on frequency and amplitude. The detector's frequency can be off
by up to ~4%/(cycles counted) (:mod:`scanvib.sim.limit_cycle`), 1% with its
fewest 4 cycles; the orbit search settles to 0.1% (``orbits.TOLERANCE``).
Measured agreement (2026-12-19): 0.03-0.16% in frequency, ≤ 0.03% in amplitude.
"""

from __future__ import annotations

import numpy as np
import pytest

from scanvib.analysis.limit_cycles import predict_limit_cycle
from scanvib.config.params import PRESETS, Config
from scanvib.errors import ParameterError
from scanvib.model.linear import closed_loop_model
from scanvib.model.loop import COLUMNS
from scanvib.sim.metrics import compute_metrics
from scanvib.sim.simulate import simulate

PAPER = PRESETS["paper"]
KHZ = 1000.0
REL = 1e-2


def _detector(config: Config, duration: float, window_start: float = 1.0) -> dict:
    """The detector's metrics of a run, and the half peak-to-peak of x̃_s over its last 3 s."""
    run = config.with_values("simulation", duration=duration, window_start=window_start)
    result = simulate(run)
    m = compute_metrics(result)
    t, rel_pos = result.data[:, COLUMNS.index("t")], result.data[:, COLUMNS.index("rel_pos")]
    m["rel_pos_amp"] = 0.5 * float(np.ptp(rel_pos[t > t[-1] - 3.0]))
    return m


def _seam(config: Config) -> Config:
    """One 100 µm weld seam at x = 0.1 m (hit at ~2 s), then a flat plate: a kick."""
    return config.with_values(
        "surface", profile="bumps", length=0.2, bump_spacing=0.2, bump_height=100e-6
    )


# ---------------------------------------------------------------- prediction


def test_predict_refuses_an_unknown_method_or_budget() -> None:
    with pytest.raises(ParameterError, match="method = 'newton'"):
        predict_limit_cycle(PAPER, method="newton")
    with pytest.raises(ParameterError, match="max_duration"):
        predict_limit_cycle(PAPER, max_duration=0.0)
    coulomb = PAPER.with_values("plant", friction="coulomb")
    with pytest.raises(ParameterError, match=r"plant\.friction = 'coulomb'"):
        predict_limit_cycle(coulomb, method="df")
    assert predict_limit_cycle(coulomb).describing == ()  # the orbit search still answers


def test_a_linear_plant_has_no_cycle_and_an_unstable_loop_is_not_searched() -> None:
    assert not predict_limit_cycle(PAPER.with_values("plant", linear=True)).sustained
    bad = PAPER.with_values("controller", alpha=600.0)
    assert np.max(closed_loop_model(bad).poles().real) > 0.0  # the linear loop grows
    p = predict_limit_cycle(bad)
    assert not p.sustained and p.orbit is None and "closed loop is unstable" in p.note


# ---------------------------------------------------------------- validation


FROM_REST = [
    ("paper, continuous", PAPER, 60.0),
    ("paper, 1 kHz", PAPER.with_values("controller", sample_rate=KHZ), 30.0),
    ("passive", PAPER.with_values("controller", kind="passive"), 20.0),
    ("alpha = 120", PAPER.with_values("controller", alpha=120.0), 20.0),
    ("T = 0.05 s, 1 kHz", PAPER.with_values("controller", T=0.05, sample_rate=KHZ), 20.0),
    ("beta = 40, 1 kHz", PAPER.with_values("controller", beta=40.0, sample_rate=KHZ), 30.0),
    ("Coulomb friction", PAPER.with_values("plant", friction="coulomb"), 30.0),
]


@pytest.mark.parametrize(("name", "config", "duration"), FROM_REST, ids=[c[0] for c in FROM_REST])
def test_prediction_from_rest_matches_the_detector_on_a_long_run(
    name: str, config: Config, duration: float
) -> None:
    m = _detector(config, duration)
    p = predict_limit_cycle(config)
    assert p.from_rest.sustained == bool(m["limit_cycle"]), name
    if m["limit_cycle"]:
        assert p.from_rest.frequency_hz == pytest.approx(m["limit_cycle_freq"], rel=REL)
        assert p.from_rest.amplitude == pytest.approx(m["limit_cycle_amp"], rel=REL)
        # ... and the cycle found from the describing function's seed is the same one.
        assert p.sustained
        assert p.frequency_hz == pytest.approx(m["limit_cycle_freq"], rel=REL)
        assert p.amplitude == pytest.approx(m["limit_cycle_amp"], rel=REL)
        assert p.rel_pos_amplitude == pytest.approx(m["rel_pos_amp"], rel=REL)


def test_paper_cycle_is_misplaced_by_the_describing_function() -> None:
    """The stick-slip cycle is far from a sinusoid: the first harmonic is 1.5× too fast."""
    df = predict_limit_cycle(PAPER, method="df")
    orbit = predict_limit_cycle(PAPER)
    assert df.sustained and orbit.sustained
    assert df.frequency_hz > 1.4 * orbit.frequency_hz
    assert df.amplitude > 1.5 * orbit.amplitude


KICKED = [
    ("beta = 40, 1 kHz", PAPER.with_values("controller", beta=40.0, sample_rate=KHZ)),
    ("beta = 10, 1 kHz", PAPER.with_values("controller", beta=10.0, sample_rate=KHZ)),
    ("passive, 1 kHz", PAPER.with_values("controller", kind="passive", sample_rate=KHZ)),
]


@pytest.mark.parametrize(("name", "config"), KICKED, ids=[c[0] for c in KICKED])
def test_a_cycle_that_rest_does_not_reach_appears_after_a_kick(name: str, config: Config) -> None:
    """β = 40 and 10: a run from rest stays dragged at the dead band's edge, but the
    predicted cycle coexists; one weld seam at 2 s starts it in the simulator."""
    m = _detector(_seam(config), 40.0, window_start=5.0)
    p = predict_limit_cycle(config)
    assert p.sustained == bool(m["limit_cycle"]), name
    if p.sustained:
        assert not p.from_rest.sustained  # bistable: rest does not reach it
        assert p.frequency_hz == pytest.approx(m["limit_cycle_freq"], rel=REL)
        assert p.amplitude == pytest.approx(m["limit_cycle_amp"], rel=REL)


def test_prediction_to_dict_and_markdown() -> None:
    p = predict_limit_cycle(PAPER.with_values("controller", alpha=120.0))
    d = p.to_dict()
    assert d["sustained"] is True and d["loop"] == "continuous" and d["method"] == "orbit"
    assert d["frequency_hz"] == p.frequency_hz and d["orbit"]["settled"] is True
    assert "| orbit search" in p.markdown() and "| describing function" in p.markdown()
    none = predict_limit_cycle(PAPER.with_values("controller", kind="passive"), method="df")
    assert none.to_dict()["frequency_hz"] is None and none.to_dict()["describing_function"] == []


def test_analyze_reports_the_prediction_and_the_flag_takes_effect(capsys) -> None:
    import json

    from scanvib.cli import main

    argv = ["analyze", "--controller", "passive"]
    for flag, expect in (("orbit", "orbit"), ("df", "df"), ("off", None)):
        assert main([*argv, "--limit-cycle", flag]) == 0
        lc = json.loads(capsys.readouterr().out)["limit_cycle"]
        assert (lc if lc is None else lc["method"]) == expect
        if lc is not None:
            assert lc["sustained"] is False and ("from_rest" in lc) == (flag == "orbit")


def test_a_config_with_real_sensors_is_analysed_on_ideal_readings() -> None:
    mems = PRESETS["mems"]  # MEMS sensors at 1 kHz; the analysis reads them ideally
    ideal = PAPER.with_values("controller", sample_rate=mems.controller.sample_rate)
    got, ref = predict_limit_cycle(mems, method="df"), predict_limit_cycle(ideal, method="df")
    assert got.loop == "sampled" and got.to_dict() == ref.to_dict()

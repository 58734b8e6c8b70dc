"""The suite objective of `scanvib tune`: recomputed by hand from independent single runs."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from scanvib.sim.hybrid import run_design
from scanvib.sim.metrics import METRIC_NAMES, N_METRICS, compute_metrics
from scanvib.studies.compare import build_cell, run_cell
from scanvib.suite import load_suite, suite_base
from scanvib.tuning.spec import FAMILIES, TuneSpec, from_unit, to_unit
from scanvib.tuning.suite_objective import (
    CYCLE_PENALTY,
    LOUD_WEIGHT,
    SPEED_FRACTION,
    SPEED_WEIGHT,
    Run,
    SuiteObjective,
    candidate_config,
    score,
)
from scanvib.tuning.tune_inputs import search_box, start_values

#: Short runs keep the test quick; the mechanics do not depend on the length.
SHORT = {"duration": 1.5, "window_start": 0.5}


def short_base():  # type: ignore[no-untyped-def]
    return suite_base().with_values("simulation", **SHORT)


def spec(family: str = "paper", **kw: object) -> TuneSpec:
    base = short_base()
    start = start_values(base, family)
    fields = {"family": family, "knobs": search_box(family, None, start), "start": start}
    return TuneSpec(**(fields | kw))  # type: ignore[arg-type]


def test_objective_equals_a_hand_recomputation_from_single_runs() -> None:
    s = spec(scenarios=("flat", "coulomb"), seeds=2)
    ev = SuiteObjective(short_base(), s)
    values = (30.0, 40.0, 0.05)
    e = ev.evaluate([values])[0]
    # Independent path: each run alone (run_design + compute_metrics), and the passive
    # reference of `scanvib compare` (its velocity-matched design) on the same seeded plant.
    db: dict[str, list[float]] = {}
    speed: dict[str, list[float]] = {}
    for r in ev.runs:
        cfg = candidate_config(r.config, "paper", s.knobs, values)
        model = candidate_config(r.nominal, "paper", s.knobs, values)
        from scanvib.discrete.sampled import design_discrete

        m = compute_metrics(run_design(cfg, design_discrete(model)))
        scn = next(x for x in load_suite(short_base(), only=[r.scenario]))
        scn = dataclasses.replace(scn, config=r.config, nominal=r.nominal)
        passive = run_cell(build_cell(scn, "passive")).metrics["vib_rms"]
        db.setdefault(r.scenario, []).append(20 * math.log10(m["vib_rms"] / passive))
        speed.setdefault(r.scenario, []).append(m["speed_error_rms"])
        assert not m["limit_cycle"]
    per = {k: float(np.median(v)) for k, v in db.items()}
    limit = SPEED_FRACTION * short_base().reference.speed
    penalty = sum(LOUD_WEIGHT * max(0.0, r - 1.0) for r in per.values())
    penalty += sum(SPEED_WEIGHT * max(0.0, float(np.median(v)) / limit - 1) for v in speed.values())
    assert e.per_scenario == pytest.approx(per, abs=1e-9)
    assert e.mean_db == pytest.approx(np.mean(list(per.values())), abs=1e-9)
    assert e.penalty == pytest.approx(penalty, rel=1e-9)
    assert e.objective == pytest.approx(e.mean_db + penalty, rel=1e-12)
    assert e.feasible and e.failed == 0


def _runs(n_seeds: int) -> list[Run]:
    base = short_base()
    return [Run(name, k, 0, base, base) for name in ("a", "b") for k in range(n_seeds)]


def test_score_penalties_follow_the_stated_formula() -> None:
    runs = _runs(3)
    metrics = np.zeros((6, N_METRICS))
    col = {k: METRIC_NAMES.index(k) for k in ("vib_rms", "speed_error_rms", "limit_cycle")}
    passive = np.full(6, 0.01)
    # Scenario a: 10^(4/20) × passive in every seed (+4 dB: 3 dB over the margin);
    # scenario b: 10 dB quieter, one seed of three with a limit cycle.
    metrics[:3, col["vib_rms"]] = 0.01 * 10 ** (4 / 20)
    metrics[3:, col["vib_rms"]] = 0.01 * 10 ** (-10 / 20)
    metrics[4, col["limit_cycle"]] = 1.0
    v_d = runs[0].config.reference.speed
    metrics[:, col["speed_error_rms"]] = 0.5 * SPEED_FRACTION * v_d  # within the limit
    e = score((1.0,), runs, metrics, passive, np.zeros(6, bool), spec())
    assert e.per_scenario == pytest.approx({"a": 4.0, "b": -10.0})
    assert e.mean_db == pytest.approx(-3.0)
    assert e.penalty == pytest.approx(LOUD_WEIGHT * 3.0 + CYCLE_PENALTY / 3)
    # Speed error at 3× its limit in scenario a's median seed: + 2 × SPEED_WEIGHT.
    metrics[:3, col["speed_error_rms"]] = 3 * SPEED_FRACTION * v_d
    e2 = score((1.0,), runs, metrics, passive, np.zeros(6, bool), spec())
    assert e2.penalty - e.penalty == pytest.approx(2 * SPEED_WEIGHT)
    # Any failed run makes the candidate infeasible.
    failed = np.zeros(6, bool)
    failed[5] = True
    e3 = score((1.0,), runs, metrics, passive, failed, spec())
    assert e3.objective == math.inf and not e3.feasible and e3.failed == 1


def test_scales_round_trip_and_keep_the_sign() -> None:
    for knob in (*FAMILIES["paper"], *FAMILIES["rig"]):
        for x in (0.0, 0.3, 0.5, 1.0):
            v = from_unit(x, knob.lo, knob.hi, knob.scale)
            assert knob.lo - 1e-12 <= v <= knob.hi + 1e-12
            assert to_unit(v, knob.lo, knob.hi, knob.scale) == pytest.approx(x, abs=1e-12)
    damping = FAMILIES["rig"][2]
    assert damping.scale == "symlog"
    assert from_unit(0.5, damping.lo, damping.hi, "symlog") == pytest.approx(0.0, abs=1e-15)
    assert (
        from_unit(0.2, damping.lo, damping.hi, "symlog")
        < 0
        < from_unit(0.8, damping.lo, damping.hi, "symlog")
    )

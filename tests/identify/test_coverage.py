"""Honest uncertainty (issue 11): the 95 % intervals of ``identify`` hold the truth.

Ten seeded synthetic rigs: plants from a Latin hypercube over the ranges
of ``tests/identify/test_pipeline.py`` (k_s/m_s 500-10000, c_s/m_s 0.5-20, d 0-2,
b_t/m_t and c_t/m_t 0.2-2), the ``mems`` sensors, a test plan from
:func:`scanvib.identify.testplan.make_plan` built on a ±20 % guess of the drive, of
the shortest duration it allows (about 13 s; short plans keep this test near
a minute, ~5 s a draw on an idle core), played by the simulator and identified.

The requirement is that each parameter's coverage is consistent with the
95 % the intervals claim. With 10 draws that is judged by a one-sided
binomial test at the 5 % level: a count of covered draws that would have
probability below 5 % if the coverage were 95 % fails (the threshold is
computed here from the binomial distribution, 8 of 10; pooled over the five
plant parameters and the head accelerometer's gain γ = 1 + s_head, 54 of 60).
Before the intervals were calibrated the drive ratios were covered in 20-30 %
of the draws (the README's figures), and 18 of 30 intervals held the truth on
the six cases of ``test_pipeline``: both are rejected at once. So that wide
intervals cannot pass it, the median half-width of each parameter must also
stay well inside the accuracy the identification is required to reach (half
of the tolerances of ``tests/identify/test_pipeline.py``); for γ, which has no
accuracy requirement, below 1 %, a third of the -3 % scale error it measures.

``bench/identify_coverage.py`` runs the same check on 60 draws.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from scanvib.config.params import PRESETS
from scanvib.identify.logs import log_from_samples
from scanvib.identify.pipeline import identify
from scanvib.identify.testplan import make_plan, shortest_duration
from scanvib.sim.openloop import play

NAMES = ("bt_mt", "ct_mt", "ks_ms", "cs_ms", "d")
DRAWS = 10
SEED = 11
LEVEL = 0.05
REQUIRED = 0.95
#: Largest median relative half-width accepted: half of the accuracy tolerances of
#: tests/identify/test_pipeline.py (relative to max(d, 0.1) for d).
WIDEST = {"bt_mt": 0.025, "ct_mt": 0.025, "ks_ms": 0.01, "cs_ms": 0.075, "d": 0.1,
          "gain": 0.01}  # fmt: skip


def plants(n: int, seed: int) -> list[tuple[dict[str, float], np.ndarray]]:
    """A seeded Latin hypercube of plants and a ±20 % guess factor of (b_t/m_t, c_t/m_t)."""
    rng = np.random.default_rng(seed)
    ranges = {"ks_ms": (500, 10000, True), "cs_ms": (0.5, 20, True), "d": (0.0, 2.0, False),
              "bt_mt": (0.2, 2, True), "ct_mt": (0.2, 2, True)}  # fmt: skip
    cols = {}
    for name, (lo, hi, log) in ranges.items():
        u = (rng.permutation(n) + rng.uniform(size=n)) / n
        cols[name] = np.exp(np.log(lo) + u * np.log(hi / lo)) if log else lo + u * (hi - lo)
    guess = rng.uniform(0.8, 1.2, size=(n, 2))
    return [({k: float(v[i]) for k, v in cols.items()}, guess[i]) for i in range(n)]


def least_covered(n: int) -> int:
    """The fewest covered draws of ``n`` consistent with coverage >= REQUIRED at LEVEL."""
    return min(k for k in range(n + 1) if stats.binom.cdf(k, n, REQUIRED) > LEVEL)


def test_the_binomial_threshold() -> None:
    assert least_covered(10) == 8 and least_covered(60) == 54
    # a coverage of 30 % (the drive ratios before calibration) is rejected at once
    assert stats.binom.cdf(round(0.3 * DRAWS), DRAWS, REQUIRED) < 1e-3
    # and so is 18 of 30, what the uncalibrated intervals held on test_pipeline's cases
    assert stats.binom.cdf(18, 30, REQUIRED) < 1e-3


@pytest.fixture(scope="module")
def outcomes() -> list[dict[str, tuple[float, float, float]]]:
    """Per draw and parameter: (truth, estimate, half-width)."""
    base = PRESETS["mems"]
    out = []
    for i, (plant, guess) in enumerate(plants(DRAWS, SEED)):
        rough = base.with_values("plant", bt_mt=plant["bt_mt"] * guess[0],
                                 ct_mt=plant["ct_mt"] * guess[1])  # fmt: skip
        limits = {"u_max": 3.0 / rough.plant.bt_mt, "speed_max": 0.1}
        plan = make_plan(rough, duration=shortest_duration(rough, **limits), **limits)
        rig = base.with_values("plant", **plant).with_values("sensors", seed=500 + i)
        result = identify([log_from_samples(play(rig, plan.t, plan.u).samples)], base)
        est = result.estimates
        row = {n: (plant[n], est[n].value, est[n].half_width) for n in NAMES}
        gain = result.fit.gain  # γ = 1 + s_head: the head accelerometer's scale error
        row["gain"] = (1.0 + rig.sensors.head_acc_scale, gain.value, gain.half_width)
        out.append(row)
    return out


@pytest.mark.parametrize("name", [*NAMES, "gain"])
def test_each_interval_covers_the_truth_as_a_95_percent_interval(
    name: str, outcomes: list[dict[str, tuple[float, float, float]]]
) -> None:
    covered = sum(abs(value - truth) <= half for truth, value, half in
                  (o[name] for o in outcomes))  # fmt: skip
    print(f"{name}: {covered}/{DRAWS} covered")
    assert covered >= least_covered(DRAWS)
    scale = [max(o[name][0], 0.1) if name == "d" else o[name][0] for o in outcomes]
    widths = [o[name][2] / s for o, s in zip(outcomes, scale, strict=True)]
    assert 0.0 < float(np.median(widths)) <= WIDEST[name]


def test_pooled_coverage(outcomes: list[dict[str, tuple[float, float, float]]]) -> None:
    covered = sum(abs(v - t) <= h for o in outcomes for t, v, h in o.values())
    assert covered >= least_covered(DRAWS * len(outcomes[0]))

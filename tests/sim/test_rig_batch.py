"""The sampled rig loop in the batch kernel: the same bits as single runs, bounded memory."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from scanvib.config.params import PRESETS, Config
from scanvib.discrete.sampled import design_discrete
from scanvib.discrete.shapers import zvd
from scanvib.errors import DIVERGED, REASON_NAMES, ParameterError, SimulationError
from scanvib.sim.batch import simulate_many
from scanvib.sim.hybrid import run_design
from scanvib.sim.metrics import METRIC_NAMES, compute_metrics
from scanvib.sim.simulate import simulate

PLATE = Path(__file__).resolve().parents[1] / "data" / "plate.csv"


def vector(metrics: dict[str, float | None]) -> np.ndarray:
    return np.array([math.nan if metrics[k] is None else metrics[k] for k in METRIC_NAMES])


@pytest.fixture(scope="module")
def base() -> Config:
    return PRESETS["mems"].with_values("simulation", duration=1.3, window_start=1.0)


def mixed(base: Config) -> list[Config]:
    """Every kind of sampled run the kernel must cover, each field varying per run."""
    return [
        base,
        base.with_values("sensors", seed=7),
        base.with_values("controller", sample_rate=2000.0),
        base.with_values("controller", sample_rate=500.0, beta=40.0),
        base.with_values("controller", delay=True),
        base.with_values("surface", profile="random", seed=3),
        base.with_values("surface", profile="bumps"),
        base.with_values("surface", profile="sine"),
        base.with_values("surface", profile="file", file=str(PLATE), length=0.2),
        base.with_values("plant", friction="coulomb"),
        base.with_values("plant", friction="viscous_coulomb", friction_viscous=0.5),
        base.with_values("faults", kind="spike", start=1.1, duration=0.05),
        base.with_values("faults", kind="stuck", start=0.5, duration=0.3),
        base.with_values("scan", pattern="raster", line_length=0.02, lines=2, dwell=0.1),
        base.with_values("sensors", enabled=False),
        base.with_values("actuator", u_max=0.3),
        base.with_values("controller", kind="passive"),
        base.with_values("simulation", save_every=7, dt=2e-4),
        PRESETS["paper"].with_values("simulation", duration=1.3, window_start=1.0),  # continuous
    ]


def test_every_kind_of_run_equals_its_single_run(base: Config) -> None:
    configs = mixed(base)
    batch = simulate_many(configs)
    assert not batch.failed.any(), batch.failure
    for i, config in enumerate(configs):
        single = vector(compute_metrics(simulate(config)))
        assert np.array_equal(batch.metrics[i], single, equal_nan=True), (i, config)


def test_given_designs_and_shapers_equal_run_design(base: Config) -> None:
    """Model mismatch (robustness) and shaped commands (compare) through the batch."""
    nominal = base.with_values("scan", pattern="raster", line_length=0.02, lines=2, dwell=0.05)
    stiffer = dataclasses.replace(nominal.plant, ks_ms=1.1 * nominal.plant.ks_ms)
    truth = dataclasses.replace(nominal, plant=stiffer)
    d = design_discrete(nominal)
    shaper = zvd(8.0, 0.05)
    batch = simulate_many(
        [truth, truth, nominal], designs=[d, d, None], shapers=[None, shaper, shaper]
    )
    assert not batch.failed.any(), batch.failure
    plain = run_design(truth, d)
    shaped = run_design(truth, d, taps=shaper.taps(d.period))
    own = run_design(nominal, design_discrete(nominal), taps=shaper.taps(d.period))
    for i, result in enumerate((plain, shaped, own)):
        assert np.array_equal(batch.metrics[i], vector(compute_metrics(result)), equal_nan=True)
    assert not np.array_equal(batch.metrics[0], batch.metrics[1])  # the shaper acts


def test_trajectories_equal_single_runs(base: Config) -> None:
    configs = [base.with_values("sensors", seed=s) for s in (1, 2)]
    batch = simulate_many(configs, keep_trajectories=True)
    for i, config in enumerate(configs):
        assert np.array_equal(batch.trajectories[i], simulate(config).data)


def test_noise_depends_on_the_seed_alone_not_on_the_split(base: Config) -> None:
    configs = [base.with_values("sensors", seed=s) for s in range(6)]
    whole = simulate_many(configs, parallel=True, threads=2)
    serial = simulate_many(configs, parallel=False)
    one_thread = simulate_many(configs, threads=1)
    pieces = [simulate_many([c], parallel=False).metrics[0] for c in configs[3:]]
    assert np.array_equal(whole.metrics, serial.metrics, equal_nan=True)
    assert np.array_equal(whole.metrics, one_thread.metrics, equal_nan=True)
    assert np.array_equal(whole.metrics[3:], np.array(pieces), equal_nan=True)
    assert len({m[0] for m in whole.metrics}) == 6  # six seeds, six different noises


def test_a_diverging_run_is_flagged_and_the_others_go_on(base: Config) -> None:
    bad = base.with_values("simulation", divergence_bound=0.01)  # x_t passes 1 cm at ~0.2 s
    with pytest.raises(SimulationError) as info:
        simulate(bad)
    batch = simulate_many([base, bad, base.with_values("sensors", seed=5)])
    assert list(batch.failed) == [False, True, False]
    assert batch.diverged_at[1] == info.value.time
    assert batch.reason[1] == DIVERGED
    assert batch.failure[1].startswith(REASON_NAMES[DIVERGED])
    assert np.isnan(batch.metrics[1]).all()


def test_a_run_refused_before_it_starts_is_reported_as_the_single_run(base: Config) -> None:
    unstable = base.with_values("controller", sample_rate=60.0)  # far below the rule
    with pytest.raises(Exception) as info:
        simulate(unstable)
    batch = simulate_many([unstable, base])
    assert list(batch.failed) == [True, False]
    assert batch.diverged_at[0] == 0.0
    assert str(info.value) in batch.failure[0]


def test_wrong_lengths_and_shapers_on_continuous_runs_are_refused(base: Config) -> None:
    from scanvib.errors import ParameterError

    with pytest.raises(ParameterError, match="designs has 1 entries for 2 runs"):
        simulate_many([base, base], designs=[None])
    with pytest.raises(ParameterError, match="shapers"):
        simulate_many([PRESETS["paper"]], shapers=[zvd(8.0, 0.05)])


PROBE = """
import json, resource, sys
from scanvib import PRESETS, simulate_many
config = PRESETS["mems"].with_values("simulation", duration=float(sys.argv[1]), window_start=1.0)
batch = simulate_many([config, config.with_values("sensors", seed=1)], threads=2)
assert not batch.failed.any(), batch.failure
print(json.dumps(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss))
"""


def peak_rss_kib(duration: float) -> int:
    out = subprocess.run(
        [sys.executable, "-c", PROBE, str(duration)],
        capture_output=True,
        text=True,
        check=True,
        timeout=900,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_a_600_s_scan_runs_in_the_memory_of_a_3_s_one() -> None:
    """Issue 13: metrics without the trajectory, noise without a precomputed array."""
    short, long = peak_rss_kib(3.0), peak_rss_kib(600.0)
    # 600 s at 1 kHz: its trajectory would be 6e6 rows x 96 B = 576 MB, its noise 9.6 MB.
    assert long <= 1.2 * short, (short, long)


def test_a_sensor_faster_than_the_substeps_is_refused(base: Config) -> None:
    """Its readings would come once per sub-step with the noise of the faster rate."""
    fast = base.with_values("sensors", head_acc_rate=20000.0)  # sub-steps: 10 kHz
    with pytest.raises(ParameterError, match=r"sensors\.head_acc_rate = 20000 Hz .* <= 10000 Hz"):
        simulate(fast)
    batch = simulate_many([fast, base.with_values("sensors", head_acc_rate=10000.0)])
    assert list(batch.failed) == [True, False]
    assert "sensors.head_acc_rate = 20000 Hz" in batch.failure[0]

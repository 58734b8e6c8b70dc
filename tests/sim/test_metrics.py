"""Metrics on synthetic signals with known values."""

from __future__ import annotations

import numpy as np
import pytest

from scanvib.config.params import Config
from scanvib.model.loop import COLUMNS
from scanvib.sim.metrics import METRIC_NAMES, compute_metrics, settling_time
from scanvib.sim.simulate import SimulationResult


def synthetic(config: Config, **columns: np.ndarray) -> SimulationResult:
    t = columns["t"]
    data = np.zeros((t.size, len(COLUMNS)))
    for name, values in columns.items():
        data[:, COLUMNS.index(name)] = values
    return SimulationResult(config=config, data=data)


def test_metrics_of_known_signals(paper: Config) -> None:
    t = np.linspace(0.0, 3.0, 30001)
    amp, freq = 0.7, 8.0  # whole periods inside the window [1, 3] s
    tau, v = 0.2, paper.reference.speed
    drive_vel = v * (1 - np.exp(-t / tau))
    result = synthetic(
        paper,
        t=t,
        rel_acc=amp * np.sin(2 * np.pi * freq * t),
        # cos(2πf t) is orthogonal to (t - 2) and to 1 on [1, 3] s, so the
        # least-squares line of this signal is exactly the trend 1e-3 t.
        rel_pos=1e-3 * t + 2e-5 * np.cos(2 * np.pi * freq * t),
        drive_vel=drive_vel,
        ref_vel=drive_vel + 0.01 * np.exp(-t),
        u=np.full_like(t, 2.0),
    )
    m = compute_metrics(result)
    assert set(m) == set(METRIC_NAMES)
    assert m["vib_rms"] == pytest.approx(amp / np.sqrt(2), rel=1e-4)
    # Sampled every 1e-4 s, the sine's crest is missed by at most half a sample:
    # 1 - cos(π f Δt) = 3.2e-6 of the amplitude.
    assert m["vib_peak"] == pytest.approx(amp, rel=1 - np.cos(np.pi * freq * 1e-4))
    # The linear trend is removed; what remains is the cosine, peak-to-peak 4e-5 m.
    assert m["rel_pos_pp_detrended"] == pytest.approx(4e-5, rel=1e-6)
    assert m["speed_error_final"] == pytest.approx(-v * np.exp(-3.0 / tau), rel=1e-9)
    assert m["speed_error_max"] == pytest.approx(0.01, rel=1e-9)
    assert m["settling_time"] == pytest.approx(tau * np.log(1 / 0.02), abs=1e-4)
    assert m["u_max"] == 2.0
    assert m["u_energy"] == pytest.approx(4.0 * 3.0, rel=1e-12)


def test_settling_time_edge_cases() -> None:
    t = np.linspace(0, 1, 11)
    assert settling_time(t, np.ones(11), 1.0, 0.02) == 0.0
    v = np.ones(11)
    v[-1] = 0.5
    assert settling_time(t, v, 1.0, 0.02) is None
    v = np.ones(11)
    v[3] = 1.1  # leaves the band once, then stays inside
    assert settling_time(t, v, 1.0, 0.02) == pytest.approx(0.4)

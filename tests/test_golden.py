"""Regression against golden data from the reference solver (tests/data).

The golden files hold the dead-zone runs of Section 4 integrated by SciPy's
DOP853 at rtol 1e-10 (see tests/data/README.md). The compiled kernel at its
default step must reproduce every column to 1e-4 of that column's peak, the
accuracy target of the simulator; x̃_s to 1e-5.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from scanvib.config.params import Config
from scanvib.sim.simulate import simulate

DATA = Path(__file__).parent / "data"
RUNS = {
    "paper_beta160.csv": {"beta": 160.0},
    "paper_beta5.csv": {"beta": 5.0},
    "paper_passive.csv": {"kind": "passive"},
}
TOLERANCE = {"rel_pos": 1e-5}
DEFAULT_TOLERANCE = 1e-4


@pytest.mark.parametrize("name", sorted(RUNS))
def test_kernel_reproduces_golden_run(paper: Config, name: str) -> None:
    golden = np.genfromtxt(DATA / name, delimiter=",", names=True)
    config = paper.with_values("controller", **RUNS[name])
    step = config.simulation.dt
    sample = float(golden["t"][1] - golden["t"][0])
    result = simulate(config.with_values("simulation", save_every=round(sample / step)))
    assert np.allclose(result.t, golden["t"], atol=1e-12)
    for column in golden.dtype.names[1:]:
        peak = np.max(np.abs(golden[column]))
        error = np.max(np.abs(result[column] - golden[column]))
        assert error <= TOLERANCE.get(column, DEFAULT_TOLERANCE) * peak, (column, error / peak)

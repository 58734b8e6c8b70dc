"""Regenerate the golden data in this folder (run by hand, never by the tests).

    .venv/bin/python tests/data/generate_golden.py

The golden runs use the reference solver (SciPy DOP853, rtol 1e-10) on the
dead-zone plant, sampled every 50 ms. Regenerate only when the model is meant
to change, and say so in the commit message.
"""

from __future__ import annotations

from pathlib import Path

from scanvib.config.params import PRESETS
from scanvib.io.files import write_csv
from scanvib.model.loop import COLUMNS as ALL
from scanvib.sim.simulate import simulate

HERE = Path(__file__).parent
COLUMNS = ("t", "drive_vel", "rel_pos", "rel_acc", "u", "err_vel")
RUNS = {
    "paper_beta160.csv": {"beta": 160.0},
    "paper_beta5.csv": {"beta": 5.0},
    "paper_passive.csv": {"kind": "passive"},
}


def main() -> None:
    for name, controller in RUNS.items():
        config = PRESETS["paper"].with_values("controller", **controller)
        config = config.with_values("simulation", solver="reference", dt=1e-3, save_every=50)
        result = simulate(config)
        data = result.data[:, [ALL.index(c) for c in COLUMNS]]
        write_csv(HERE / name, COLUMNS, data)


if __name__ == "__main__":
    main()

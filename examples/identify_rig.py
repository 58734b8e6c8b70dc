"""Identify a rig's plant from a log, then simulate the paper's design on the identified plant.

The "rig" here is simulated: a plant that is not the paper's (k_s/m_s = 4000
1/s², c_s/m_s = 3 1/s, d = 0.5 m/s², b_t/m_t = 0.8 m/s² per input unit,
c_t/m_t = 0.6 1/s) with the ``mems`` accelerometers and encoder. The rig side
uses the command line exactly as on a real rig:

1. ``scanvib testplan`` writes an excitation input from a rough guess of the
   drive (b_t/m_t and c_t/m_t about 10 % off);
2. ``scanvib simulate --controller open-loop --input plan.csv --log rig.csv``
   plays it on the simulated rig and records the sensor log (on a real rig:
   play the plan and log t, u, drive_vel, drive_acc, head_acc).

The Python side reads the log (:func:`scanvib.read_log`), identifies the five
plant ratios with 95 % intervals (:func:`scanvib.identify`), prints them
beside the truth, and simulates the paper's design (continuous, ideal
sensors) on the identified plant and on the true one.

Writes the plan and the log into the folder given as the first argument, or
into a temporary folder that is removed afterwards.
Run: ``python examples/identify_rig.py [FOLDER]``.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import tempfile
from pathlib import Path

from scanvib import PRESETS, compute_metrics, identify, read_log, simulate

#: The rig's true plant (unknown to the identification).
TRUTH = {"bt_mt": 0.8, "ct_mt": 0.6, "ks_ms": 4000.0, "cs_ms": 3.0, "d": 0.5}
#: The rough guess of the drive the test plan is built from.
GUESS = {"bt_mt": 0.88, "ct_mt": 0.54}


def scanvib(*args: str) -> None:
    """Run one ``scanvib`` command (the rig side), stopping on failure."""
    subprocess.run([sys.executable, "-m", "scanvib", *args], check=True, stdout=subprocess.DEVNULL)


def sets(values: dict[str, float]) -> list[str]:
    return [arg for k, v in values.items() for arg in ("--set", f"plant.{k}={v!r}")]


def run(folder: Path) -> None:
    plan, log_path = folder / "plan.csv", folder / "rig.csv"
    scanvib("testplan", "--preset", "mems", "--out", str(plan), "--u-max", "4",
            "--speed-max", "0.1", "--duration", "14", *sets(GUESS))  # fmt: skip
    scanvib("simulate", "--preset", "mems", "--controller", "open-loop", "--input", str(plan),
            "--log", str(log_path), *sets(TRUTH))  # fmt: skip

    log = read_log(log_path)
    found = identify([log], PRESETS["mems"])
    print(f"{'ratio':<6} {'identified':>12} {'± 95 %':>10} {'truth':>10}")
    for name, est in found.estimates.items():
        print(f"{name:<6} {est.value:12.6g} {est.half_width:10.2g} {TRUTH[name]:10.6g}")

    paper = PRESETS["paper"]
    identified = dataclasses.replace(paper, plant=found.config.plant)
    true_plant = paper.with_values("plant", **TRUTH)
    for label, config in (("identified", identified), ("truth", true_plant)):
        m = compute_metrics(simulate(config))
        print(f"paper design on the {label} plant: vib_rms = {m['vib_rms']:.6e} m/s², "
              f"speed_error_final = {m['speed_error_final']:.6e} m/s")  # fmt: skip


def main() -> None:
    if len(sys.argv) > 1:
        folder = Path(sys.argv[1])
        folder.mkdir(parents=True, exist_ok=True)
        run(folder)
    else:
        with tempfile.TemporaryDirectory(prefix="scanvib-identify-") as tmp:
            run(Path(tmp))


if __name__ == "__main__":
    main()

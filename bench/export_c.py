"""Cost of one sampled-controller step: exported C against Python, in the same run.

The mems design at 1 kHz is exported (``scanvib export-c``) in float64 and
float32; its ``test_vectors`` program, compiled with ``gcc -O2``, replays the
3000 recorded samples many times and reports ns per step (``clock()``, the
replay loop included). The same samples then go through

* ``scanvib.discrete.controller.Controller.step`` (the Python object: one call per sample),
* the compiled ``controller_step`` called from Python through numba's dispatcher, as
  ``Controller.step`` did until it called the compiled entry point directly (the
  dispatcher resolves the types of the records on every call),
* ``Controller.run`` (all the samples in one compiled call), and
* the compiled ``controller_step`` called in a loop inside numba,

and the ratios to the float64 C step are printed; the rig controller that
``scanvib design`` makes for the same rig is exported and timed in C too (same
state size, so the same multiply-adds). Each figure is the best of
``--repeats`` runs.

Usage: ``python bench/export_c.py [--passes N] [--repeats R] [--json FILE]``.
"""

from __future__ import annotations

import argparse
import json
import platform
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numba
import numpy as np
from numba import njit

from run import best  # the timer of bench/run.py (this folder is on sys.path)
from scanvib.config.params import PRESETS
from scanvib.discrete.controller import (
    Controller,
    ControllerState,
    controller_step,
    new_state,
    reset_state,
)
from scanvib.discrete.sampled import N_MEAS, DesignRecord, design_discrete
from scanvib.export.c import export_c
from scanvib.suite import suite_base
from scanvib.tuning.design import design_config
from scanvib.version import __version__


@njit(cache=True)
def _numba_replay(
    samples: np.ndarray, passes: int, design: DesignRecord, state: ControllerState, u0: float
) -> float:
    m = np.zeros(N_MEAS)
    total = 0.0
    for _ in range(passes):
        reset_state(state, u0)
        u = u0
        for k in range(samples.shape[0]):
            for j in range(N_MEAS):
                m[j] = samples[k, 1 + j]
            u = controller_step(design, state, m, u)
            total += u
    return total


def machine() -> dict[str, Any]:
    """CPU (``lscpu | head``), compiler and library versions."""
    lscpu = subprocess.run(["lscpu"], capture_output=True, text=True).stdout.splitlines()
    gcc = subprocess.run(["gcc", "--version"], capture_output=True, text=True).stdout
    return {
        "lscpu": [" ".join(line.split()) for line in lscpu[:15]],
        "gcc": gcc.splitlines()[0],
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "scanvib": __version__,
    }


def c_step_ns(folder: Path, passes: int, repeats: int) -> float:
    """Best ns per step of the exported C over ``repeats`` timed replays."""
    exe = folder / "test_vectors"
    subprocess.run(
        ["gcc", "-std=c99", "-O2", "-o", str(exe), "test_vectors.c", "scanvib_ctrl.c", "-lm"],
        cwd=folder, check=True,
    )  # fmt: skip
    best = np.inf
    for _ in range(repeats):
        out = subprocess.run([str(exe), "vectors.csv", str(passes)], cwd=folder,
                             capture_output=True, text=True, check=True).stdout  # fmt: skip
        best = min(best, float(re.search(r"step: (\S+) ns", out).group(1)))  # type: ignore[union-attr]
    return best


def run(passes: int, repeats: int) -> dict[str, Any]:
    """Export, compile and time; returns the figures (ns per step) and the ratios."""
    config = PRESETS["mems"]
    with tempfile.TemporaryDirectory() as tmp:
        folders = {p: Path(tmp) / p for p in ("float64", "float32")}
        for precision, folder in folders.items():
            _, vectors = export_c(config, folder, sample_rate=1000.0, precision=precision)
        c_ns = {p: c_step_ns(f, passes, repeats) for p, f in folders.items()}
        # The rig controller (scanvib design) on the same rig, float64, in the same run.
        rig_folder = Path(tmp) / "rig"
        rig = design_config(suite_base(config))
        export_c(rig, rig_folder, sample_rate=1000.0, precision="float64")
        c_ns["rig_float64"] = c_step_ns(rig_folder, passes, repeats)
    samples, d = vectors.data[:, :6], design_discrete(vectors.config)
    n = samples.shape[0]
    rows = samples.tolist()  # Python floats, as a rig's driver passes them

    def python_object() -> None:
        ctrl = Controller(d)
        ctrl.offsets[:] = vectors.offsets
        for _, vel, acc, head, command, _u in rows:
            ctrl.step(vel, acc, head, command)

    def python_dispatch() -> None:
        rec, st, m = d.record(), new_state(d), np.zeros(N_MEAS)
        st.offsets[:] = vectors.offsets
        u = d.initial_u
        for _, vel, acc, head, command, _u in rows:
            m[0], m[1], m[2], m[3] = vel, acc, head, command
            u = controller_step(rec, st, m, u)

    readings = np.ascontiguousarray(samples[:, 1:5])

    def python_run() -> None:
        ctrl = Controller(d)
        ctrl.offsets[:] = vectors.offsets
        for _ in range(passes):
            ctrl.reset()
            ctrl.run(readings)

    state = new_state(d)
    state.offsets[:] = vectors.offsets
    args = (d.record(), state, d.initial_u)
    _numba_replay(samples, 1, *args)  # compile (or load from the cache) first
    python_run()
    py_ns = 1e9 * best(python_object, repeats) / n
    dispatch_ns = 1e9 * best(python_dispatch, repeats) / n
    run_ns = 1e9 * best(python_run, repeats) / (n * passes)
    nb_ns = 1e9 * best(lambda: _numba_replay(samples, passes, *args), repeats) / (n * passes)
    return {
        "machine": machine(),
        "steps_per_replay": n,
        "passes": passes,
        "c_float64_ns": c_ns["float64"],
        "c_float32_ns": c_ns["float32"],
        "c_rig_float64_ns": c_ns["rig_float64"],
        "ratio_rig_over_paper_c": c_ns["rig_float64"] / c_ns["float64"],
        "python_controller_step_ns": py_ns,
        "python_dispatcher_step_ns": dispatch_ns,
        "python_controller_run_ns": run_ns,
        "numba_controller_step_ns": nb_ns,
        "ratio_python_object_over_c": py_ns / c_ns["float64"],
        "ratio_numba_over_c": nb_ns / c_ns["float64"],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--passes", type=int, default=1000, help="replays per C/numba timing")
    parser.add_argument("--repeats", type=int, default=5, help="best of this many timings")
    parser.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    args = parser.parse_args(argv)
    if shutil.which("gcc") is None:
        print("bench/export_c.py: gcc is needed", file=sys.stderr)
        return 2
    r = run(args.passes, args.repeats)
    print("\n".join(r["machine"]["lscpu"][:10]))
    print(f"{r['machine']['gcc']}; numba {r['machine']['numba']}\n")
    print(f"C step, float64, gcc -O2           {r['c_float64_ns']:9.1f} ns")
    print(f"C step, float32, gcc -O2           {r['c_float32_ns']:9.1f} ns")
    print(f"C step, rig controller, float64    {r['c_rig_float64_ns']:9.1f} ns"
          f"  ({r['ratio_rig_over_paper_c']:.2f}x the paper controller's)")  # fmt: skip
    print(f"numba controller_step in a loop    {r['numba_controller_step_ns']:9.1f} ns"
          f"   ({r['ratio_numba_over_c']:.2f} x C)")  # fmt: skip
    print(f"Python Controller.step             {r['python_controller_step_ns'] / 1e3:9.3f} µs"
          f"   ({r['ratio_python_object_over_c']:.0f} x C)")  # fmt: skip
    print(f"Python step through the dispatcher {r['python_dispatcher_step_ns'] / 1e3:9.3f} µs"
          "   (Controller.step before)")  # fmt: skip
    print(f"Python Controller.run, per sample  {r['python_controller_run_ns']:9.1f} ns")
    if args.json:
        Path(args.json).write_text(json.dumps(r, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

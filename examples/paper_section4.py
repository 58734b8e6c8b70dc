"""Reproduce Section 4 of the paper: the passive drive against Eq. (17) for three β.

Simulates the ``paper`` preset (Table 2 with the design of Section 4: α = 60
1/s, T = 0.1 s) for 3 s with β = 5, 10 and 160 1/s, and the velocity-matched
passive input u = (c_t/b_t)·V_d. For each run it prints the vibration RMS
(the RMS of the relative acceleration x̃̈_s over the scan window 1-3 s, m/s²)
and the speed error at the end of the run (m/s). Section 4 claims that the
vibration shrinks as β grows and that the passive drive vibrates far more
than the controlled one; the last line gives that ratio.

Without integral action Eq. (17) leaves a steady-state speed error of
−(c_t/m_t)/(β + c_t/m_t)·V_d (docs/model.md, section 9), printed beside the
simulated one.

Writes no file. Run: ``python examples/paper_section4.py``.
"""

from __future__ import annotations

import math

from scanvib import PRESETS, compute_metrics, simulate

BETAS = (5.0, 10.0, 160.0)


def main() -> None:
    base = PRESETS["paper"]
    runs = {f"beta_{b:g}": base.with_values("controller", beta=b) for b in BETAS}
    runs["passive"] = base.with_values("controller", kind="passive")
    plant, speed = base.plant, base.reference.speed

    print(f"{'run':<10} {'vib_rms [m/s²]':>15} {'speed error [m/s]':>18} {'predicted':>13}")
    vib: dict[str, float] = {}
    for name, config in runs.items():
        metrics = compute_metrics(simulate(config))
        vib[name] = float(metrics["vib_rms"])
        error = float(metrics["speed_error_final"])
        if config.controller.kind == "paper":
            beta = config.controller.beta
            predicted = f"{-plant.ct_mt / (beta + plant.ct_mt) * speed:13.6e}"
        else:
            predicted = f"{'—':>13}"
        print(f"{name:<10} {vib[name]:15.6e} {error:18.6e} {predicted}")

    ratio = vib["passive"] / vib["beta_160"]
    print(
        f"passive / controlled (beta 160) vib_rms = {ratio:.4g} ({20 * math.log10(ratio):.1f} dB)"
    )


if __name__ == "__main__":
    main()

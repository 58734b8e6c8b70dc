"""Sweep a small grid of designs in one batch, then tune α, β, T under a limit on |u|.

:func:`scanvib.simulate_many` runs a 3 × 3 grid over α (virtual damping
gain, 1/s) and β (controller gain, 1/s) of the paper's design in one
parallel batch and prints each run's vibration RMS (m/s²), peak input |u|
and final speed error (m/s). :func:`scanvib.tune` then searches α, β (within
5-200 1/s) and T for the least vibration with |u| ≤ 1 (input units), with tiny search
settings (3 grid points per gain, 10 refinement iterations) so that it takes
seconds; the last lines give the chosen design and its metrics beside the
paper's design.

On the dead-zone plant a 3 s window rewards designs whose head simply
sticks; check a tuned design on a long run before trusting it.

Writes no file. Run: ``python examples/sweep_and_tune.py``.
"""

from __future__ import annotations

import itertools

from scanvib import PRESETS, compute_metrics, simulate, simulate_many, tune

ALPHAS = (30.0, 60.0, 120.0)
BETAS = (10.0, 40.0, 160.0)
U_MAX = 1.0
BETA_RANGE = (5.0, 200.0)


def main() -> None:
    base = PRESETS["paper"]
    designs = list(itertools.product(ALPHAS, BETAS))
    configs = [base.with_values("controller", alpha=a, beta=b) for a, b in designs]
    batch = simulate_many(configs)
    print(f"{'alpha':>6} {'beta':>6} {'vib_rms [m/s²]':>15} {'u_max':>9} {'speed error [m/s]':>18}")
    for i, (alpha, beta) in enumerate(designs):
        m = batch.run_metrics(i)
        print(f"{alpha:6g} {beta:6g} {m['vib_rms']:15.9e} {m['u_max']:9.4g} "
              f"{m['speed_error_final']:18.9e}")  # fmt: skip

    result = tune(base, u_max=U_MAX, ranges={"controller.beta": BETA_RANGE}, coarse=3, maxiter=10)
    chosen = result.config.controller
    m = compute_metrics(simulate(result.config))
    paper = compute_metrics(simulate(base))
    print(f"tuned: alpha = {chosen.alpha:.6g}, beta = {chosen.beta:.6g}, T = {chosen.T:.6g}")
    print(f"tuned: vib_rms = {m['vib_rms']:.6e} m/s², u_max = {m['u_max']:.6g} (limit {U_MAX:g})")
    print(f"paper: vib_rms = {paper['vib_rms']:.6e} m/s², u_max = {paper['u_max']:.6g}")


if __name__ == "__main__":
    main()

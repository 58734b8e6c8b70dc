"""Sweep a small grid of designs in one batch, then tune α, β, T on the long-scan suite.

:func:`scanvib.simulate_many` runs a 3 × 3 grid over α (virtual damping
gain, 1/s) and β (controller gain, 1/s) of the paper's design (``paper``
preset, continuous controller) in one parallel batch and prints each run's
vibration RMS (m/s²), peak input |u| and final speed error (m/s).

:func:`scanvib.tune` then searches the ``paper`` family (α, β within 20-300 1/s,
T) on the long-scan suite (:mod:`scanvib.suite`): the suite's rig (``mems``
sensors, sampled at 1 kHz, |u| ≤ 0.3), each candidate judged in dB of
vibration relative to the velocity-matched passive input, plus penalties
(louder than passive, limit cycles, speed error over 2 % of V_d). The suite
scans for 30 s scored from 1 s; for this example's speed the scans are
shortened to 1.5 s scored from 0.5 s, on the ``flat`` scenario only, with one
search seed, 2 random starts and 10 Nelder–Mead evaluations per refinement
(the start and the best candidates are then judged again on 8 more seeds). On
such short scans the start-up transient dominates the speed error, so the
speed-error penalty dominates the objective: run ``scanvib tune`` on the full
suite before trusting a design. The last lines give the chosen design and
the start (the ``mems`` preset's α, β, T), judged on the same 9 seeds.

Writes no file. Run: ``python examples/sweep_and_tune.py``.
"""

from __future__ import annotations

import itertools

from scanvib import PRESETS, Config, simulate_many, suite_base, tune

ALPHAS = (30.0, 60.0, 120.0)
BETAS = (10.0, 40.0, 160.0)
BETA_RANGE = (20.0, 300.0)
#: The example's short scans (the suite's are 30 s scored from 1 s).
DURATION, WINDOW_START = 1.5, 0.5


def suite_rig() -> Config:
    """The suite's base rig (:func:`scanvib.suite_base`), on the example's short scans.

    The ``mems`` preset sampled at 1 kHz with the causal hold (no computation
    delay) and |u| ≤ 0.3.
    """
    return suite_base().with_values("simulation", duration=DURATION, window_start=WINDOW_START)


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

    result = tune(
        suite_rig(), scenarios=["flat"], seeds=1, starts=2, maxiter=10,
        ranges={"controller.beta": BETA_RANGE},
    )  # fmt: skip
    seeds = result.spec.seeds + result.spec.confirm
    print(f"candidates simulated: {result.evaluations}; judged on {seeds} seeds")
    for name, e in (("tuned", result.best), ("start", result.start)):
        alpha, beta, T = e.values
        flat = e.metrics["flat"]
        print(f"{name}: alpha = {alpha:.17g}, beta = {beta:.17g}, T = {T:.17g}")
        print(f"{name}: objective = {e.objective:.12g} dB, flat = {e.per_scenario['flat']:.12g} dB "
              f"vs passive, u_max = {flat['u_max']:.6g}, "
              f"speed_error_rms = {flat['speed_error_rms']:.12e} m/s")  # fmt: skip


if __name__ == "__main__":
    main()

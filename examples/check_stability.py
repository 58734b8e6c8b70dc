"""Is my design stable? The linear analysis of a design: poles, margins, Theorem 1.

Analyses the paper's design (``paper`` preset) with :func:`scanvib.analyze`,
which returns an ``Analysis`` (a frozen dataclass with ``to_dict()``), and
prints the closed-loop poles (rad/s), the dominant pole, the stability
margins of the loop broken at the motor input, the gains at which the loop
goes unstable when one moves at a time, the coefficients A₁…A₄ of G_s
(Eq. 14) with the Routh-Hurwitz verdict, and whether the sufficient
conditions of Theorem 1 hold. It then checks the α boundary (just below it
the loop is stable, just above it is not), and shows the paper's
"positive coefficients" argument failing: at α = 40 1/s, T = 0.005 s every
A_i is positive, and G_s is still unstable.

Writes no file. Run: ``python examples/check_stability.py``.
"""

from __future__ import annotations

from scanvib import PRESETS, analyze

UNITS = {"alpha": "1/s", "beta": "1/s", "T": "s"}


def main() -> None:
    design = PRESETS["paper"]
    a = analyze(design)
    print(f"stable = {a.stable}")
    print(f"max_real_part = {a.max_real_part:.6g} 1/s")
    for pole in a.poles:
        print(f"pole = {pole.value.real:.6g} {pole.value.imag:+.6g}j rad/s")
    dom = a.dominant_pole
    print(f"dominant_pole = {dom.value.real:.6g} {dom.value.imag:+.6g}j rad/s "
          f"(damping {dom.damping:.3g})")  # fmt: skip
    m = a.margins.to_dict()  # with the units in the keys
    print(f"phase_margin = {m['phase_margin_deg']:.6g} deg")
    print(f"gain_crossover = {m['gain_crossover_rad_s']:.6g} rad/s")
    print(f"delay_margin = {m['delay_margin_s']:.6g} s")
    print(f"gain_margin_db = {m['gain_margin_db']:.6g}")
    for gain, edge in a.stability_boundaries.items():
        found = [
            f"{side} {edge['unstable_' + side]:.6g} {UNITS[gain]}"
            for side in ("below", "above")
            if edge["unstable_" + side] is not None
        ]
        print(f"{gain}: unstable {' and '.join(found) if found else 'nowhere in the search'}")
    for name, value in a.gs_coefficients.items():
        print(f"{name} = {value:.10g}")
    print(f"gs_stable = {a.gs_stable}")
    print(f"theorem1_holds = {a.theorem1.holds} (minimal beta: {a.theorem1.minimal_beta})")

    # The α boundary, checked by analysing designs on either side of it.
    alpha_max = a.stability_boundaries["alpha"]["unstable_above"]
    for factor in (0.99, 1.01):
        alpha = factor * alpha_max
        b = analyze(design.with_values("controller", alpha=alpha))
        print(f"alpha = {alpha:.6g}: stable = {b.stable}, max_real_part = {b.max_real_part:.4g}")

    # Positive coefficients do not make G_s stable (docs/model.md, section 7).
    c = analyze(design.with_values("controller", alpha=40.0, T=0.005))
    coeffs = ", ".join(f"{k} = {v:.6g}" for k, v in c.gs_coefficients.items())
    print(f"counter-example alpha = 40, T = 0.005: {coeffs}")
    print(f"counter-example gs_stable = {c.gs_stable}")
    # The whole analysis is also one JSON-ready dict (what `scanvib analyze` prints).
    print(f"analysis keys = {len(a.to_dict())}")


if __name__ == "__main__":
    main()

"""``scanvib analyze`` for the rig controller (``controller.kind = 'rig'``).

The paper's analysis (G_s of Eq. 14, Routh–Hurwitz on it, A_z, Theorem 1,
the α/β/T maps) is about Eq. (17) and says nothing about the rig controller.
For that controller :func:`analyze_rig` reports what decides a rig design
(the law: :mod:`scanvib.discrete.rig_design`):

* the continuous closed-loop poles with the spring engaged (f = g), and with
  the head free inside the dead band, where x̃̈_s = −ẍ_t
  (:func:`scanvib.discrete.rig_design.loop_matrix`); inside the band two poles
  sit at 0: the band-passed estimate cannot see a constant relative drift;
* the sample-rate rule (:func:`scanvib.discrete.sample_rate.sample_rate_rule`):
  ω_max·h and the spectral radius of the sampled loop, and with one more
  sample of delay;
* gain, phase and delay margins of the loop broken at the motor input, from
  python-control's :func:`control.stability_margins` on L(s) = −K(s)P(s), with
  P the plant from u to the readings m = [ẋ_t, ẍ_t, ẍ_s, 0] and K the controller
  from m to u (u = K m closes the loop with a plus sign).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from scanvib.analysis.stability import Pole
from scanvib.config.params import Config
from scanvib.discrete.rig_design import loop_matrix, plant_readings, rig_matrices
from scanvib.discrete.sample_rate import sample_rate_rule
from scanvib.errors import ParameterError

__all__ = ["RigAnalysis", "analyze_rig", "loop_gain"]


def loop_gain(config: Config) -> Any:
    """L(s) = −K(s)·P(s) of the rig controller, broken at the motor input (python-control).

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> L = loop_gain(PRESETS["mems"].with_values("controller", kind="rig"))
    >>> L.ninputs, L.noutputs
    (1, 1)
    """
    import control

    A_p, b, C, d = plant_readings(config)
    plant = control.ss(A_p, b[:, None], C, d[:, None])
    A, B, Cu, Du = rig_matrices(config)
    controller = control.ss(A, B, Cu[None, :], Du[None, :])
    return -controller * plant


@dataclass(frozen=True)
class RigAnalysis:
    """The linear analysis of a rig-controller design (:func:`analyze_rig`).

    Attributes
    ----------
    config : Config
    poles, free_poles : tuple of Pole
        Continuous closed-loop poles, spring engaged / head free (rad/s).
    sample_rule : dict
        :func:`scanvib.discrete.sample_rate.sample_rate_rule` of the design.
    margins : dict
        ``gain_margin_db``, ``phase_margin_deg``, ``delay_margin_s`` (inf: none) and
        the crossover frequencies (rad/s).
    """

    config: Config
    poles: tuple[Pole, ...]
    free_poles: tuple[Pole, ...]
    sample_rule: dict[str, Any]
    margins: dict[str, float]

    @property
    def stable(self) -> bool:
        """All spring-engaged poles in the open left half plane, and the sampled loop stable."""
        return max(p.value.real for p in self.poles) < 0 and self.sample_rule["spectral_radius"] < 1

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready figures (poles as re, im, damping, natural frequency)."""

        def pole(p: Pole) -> dict[str, float]:
            return {"re": p.value.real, "im": p.value.imag, "damping": p.damping,
                    "natural_frequency": p.natural_frequency}  # fmt: skip

        dominant = max(self.poles, key=lambda p: (p.value.real, p.value.imag))
        return {
            "kind": "rig",
            "stable": self.stable,
            "max_real_part": dominant.value.real,
            "dominant_pole": pole(dominant),
            "poles": [pole(p) for p in self.poles],
            "free_head_poles": [pole(p) for p in self.free_poles],
            "sample_rate_rule": self.sample_rule,
            "margins": self.margins,
        }

    def markdown(self) -> str:
        """``analysis.md``: the verdict, the poles, the rule and the margins."""
        d, r, m = self.to_dict(), self.sample_rule, self.margins
        lines = [
            "# Linear analysis of the rig controller", "",
            f"Stable: **{d['stable']}** (slowest pole Re p = {d['max_real_part']:.4g} 1/s; "
            f"sampled at {self.config.controller.sample_rate:g} Hz, spectral radius "
            f"{r['spectral_radius']:.6g}, with one more sample of delay "
            f"{r['spectral_radius_one_more_delay']:.6g}).", "",
            f"Sample-rate rule: ω_max·h = {r['max_pole_times_h']:.3g} (limit {r['limit']}), "
            f"lowest rate {r['min_rate_hz']:.4g} Hz.", "",
            f"Margins at the motor input: gain {m['gain_margin_db']:.4g} dB, phase "
            f"{m['phase_margin_deg']:.4g}° at {m['gain_crossover_rad_s']:.4g} rad/s, delay "
            f"{m['delay_margin_s']:.4g} s.", "",
            "| poles, spring engaged [rad/s] | poles, head free in the band [rad/s] |",
            "|---|---|",
        ]  # fmt: skip
        a = [f"{p.value.real:.4g}{p.value.imag:+.4g}j" for p in self.poles]
        b = [f"{p.value.real:.4g}{p.value.imag:+.4g}j" for p in self.free_poles]
        for i in range(max(len(a), len(b))):
            lines.append(f"| {a[i] if i < len(a) else ''} | {b[i] if i < len(b) else ''} |")
        return "\n".join(lines) + "\n"

    def write(self, out: str | Path) -> list[Path]:
        """Write ``analysis.md`` into the folder ``out``."""
        from scanvib.io.files import write_text

        return [write_text(Path(out) / "analysis.md", self.markdown())]


def _margins(config: Config) -> dict[str, float]:
    import control

    gm, pm, _sm, wpc, wgc, _wms = control.stability_margins(loop_gain(config))

    def finite(x: float) -> float:
        return float(x) if x is not None and np.isfinite(x) and x > 0 else math.inf

    gm_db = 20 * math.log10(gm) if np.isfinite(gm) and gm > 0 else math.inf
    pm = float(pm) if np.isfinite(pm) else math.inf
    delay = (
        math.radians(pm) / float(wgc) if math.isfinite(pm) and finite(wgc) < math.inf else math.inf
    )
    return {"gain_margin_db": gm_db, "phase_margin_deg": pm,
            "phase_crossover_rad_s": finite(wpc), "gain_crossover_rad_s": finite(wgc),
            "delay_margin_s": delay}  # fmt: skip


def analyze_rig(config: Config) -> RigAnalysis:
    """The linear analysis of the rig controller of ``config`` (module docstring).

    Raises
    ------
    ParameterError
        If ``controller.kind`` is not ``'rig'``.

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> from scanvib.tuning.design import design_config
    >>> a = analyze_rig(design_config(PRESETS["mems"]))
    >>> a.stable, a.sample_rule["spectral_radius"] < 1
    (True, True)
    """
    if config.controller.kind != "rig":
        raise ParameterError(
            f"controller.kind = {config.controller.kind!r} is not the rig controller; "
            "allowed: 'rig' (scanvib.analysis.report.analyze covers the others)"
        )
    poles = np.linalg.eigvals(loop_matrix(config, rig_matrices(config)))
    free = np.linalg.eigvals(loop_matrix(config, rig_matrices(config), spring=False))

    def ordered(z: np.ndarray) -> tuple[Pole, ...]:
        return tuple(Pole.of(p) for p in sorted(z, key=lambda p: (p.real, p.imag)))

    return RigAnalysis(config, ordered(poles), ordered(free), sample_rate_rule(config),
                       _margins(config))  # fmt: skip

"""Limit cycles of the dead-zone loop: :func:`predict_limit_cycle` → :class:`LimitCyclePrediction`.

Two methods, one record. The describing function
(:mod:`scanvib.analysis.describing`) solves the first-harmonic balance
G(jω)·N(A) = 1 of the dead zone against the linear loop, continuous or sampled.
The paper's cycle is a stick-slip relaxation (the head sticks for most of each
half period), far from a sinusoid, and the describing function misplaces it:
1.49 Hz and 13.1 mm/s predicted, 0.952 Hz and 6.02 mm/s simulated. The verdict,
frequency and amplitude therefore come from a periodic-orbit search on the
simulator's own loop (:mod:`scanvib.analysis.orbits`), seeded with the
describing function's orbit, and a second search from the simulator's start
(rest) says whether a run reaches the cycle: with β = 40 or 10 1/s at 1 kHz the
cycle coexists with a stable scan (the head dragged at the edge of the dead
band), so a run from rest stays quiet until a kick (a weld seam) starts it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from scanvib.analysis.describing import DescribingFunction, describing_function
from scanvib.config.params import Config
from scanvib.errors import ParameterError
from scanvib.model.linear import closed_loop_model

__all__ = ["METHODS", "LimitCyclePrediction", "predict_limit_cycle"]

#: Prediction methods: describing function only, or describing function + orbit search.
METHODS = ("df", "orbit")


def _df_seed(config: Config, df: DescribingFunction) -> np.ndarray:
    """The describing function's orbit at phase 0 (g = A, its peak) as a state deviation."""
    m = closed_loop_model(config)  # the continuous loop, also for a sampled config
    w = 2.0 * math.pi * df.frequency_hz
    b = m.B[:, m.inputs.index("disturbance")]
    delta = -(1.0 - df.gain) * df.g_amplitude
    x = np.linalg.solve(1j * w * np.eye(m.A.shape[0]) - m.A, b * delta)
    return x.real


@dataclass(frozen=True)
class LimitCyclePrediction:
    """Whether the dead-zone loop sustains an oscillation, and its frequency and amplitude.

    Attributes
    ----------
    sustained : bool
        ``orbit``: an attracting cycle exists (a seeded search settled on one, or
        the run from rest reached one). ``df``: a stable first-harmonic solution
        exists.
    frequency_hz : float
        Frequency of the cycle, Hz (NaN without one).
    amplitude : float
        Half peak-to-peak of ẋ_t − v_td, m/s, as the detector
        ``limit_cycle_amp`` of :mod:`scanvib.sim.metrics` measures it (NaN without
        a cycle; for ``df``, the first harmonic's amplitude).
    rel_pos_amplitude : float
        The same of x̃_s, m.
    method : str
        ``df`` (describing function) or ``orbit`` (orbit search seeded by it).
    loop : str
        ``continuous`` or ``sampled``.
    describing : tuple of DescribingFunction
        Every first-harmonic solution (empty: none, or a law without one).
    orbit : OrbitResult or None
        The orbit search from the describing function's orbit (``method = 'orbit'``):
        whether an attracting cycle exists.
    from_rest : OrbitResult or None
        The same search from the simulator's start (rest, speed step at t = 0):
        whether a run reaches the cycle within the budget. A cycle can coexist
        with a stable scan (the head dragged at the edge of the dead band), so
        ``orbit.sustained`` and ``from_rest.sustained`` can differ.
    note : str
        Why nothing was searched (a run the simulator refuses or knows to fail), or "".
    """

    sustained: bool
    frequency_hz: float
    amplitude: float
    rel_pos_amplitude: float
    method: str
    loop: str
    describing: tuple[DescribingFunction, ...] = ()
    orbit: Any = None
    from_rest: Any = None
    note: str = ""

    def to_dict(self) -> dict[str, Any]:
        """The JSON-ready form (NaN as None); the ``limit_cycle`` entry of ``scanvib analyze``."""

        def num(x: float) -> float | None:
            return None if not math.isfinite(x) else float(x)

        out: dict[str, Any] = {
            "sustained": self.sustained,
            "frequency_hz": num(self.frequency_hz),
            "amplitude_m_s": num(self.amplitude),
            "rel_pos_amplitude_m": num(self.rel_pos_amplitude),
            "method": self.method,
            "loop": self.loop,
            "describing_function": [s.to_dict() for s in self.describing],
            "note": self.note,
        }
        for key in ("orbit", "from_rest"):
            o = getattr(self, key)
            if o is not None:
                out[key] = {
                    "sustained": o.sustained, "settled": o.settled,
                    "frequency_hz": num(o.frequency_hz), "amplitude_m_s": num(o.amplitude),
                    "rel_pos_amplitude_m": num(o.rel_pos_amplitude), "cycles": o.cycles,
                    "duration_s": o.duration,
                }  # fmt: skip
        return out

    def markdown(self) -> str:
        """A short Markdown section for ``analysis.md``."""
        lines = ["## Limit cycle of the dead-zone loop", ""]
        lines.append(f"Loop: {self.loop}; method: {self.method}. {self.note}".rstrip())
        lines.append("")
        lines.append("| method | sustained | frequency [Hz] | amplitude of ẋ_t − v_td [mm/s] |")
        lines.append("|---|---|---|---|")
        for s in self.describing:
            lines.append(f"| describing function{'' if s.stable else ' (unstable)'} | "
                         f"{s.stable} | {s.frequency_hz:.3f} | "
                         f"{1e3 * s.speed_error_amplitude:.2f} |")  # fmt: skip
        if not self.describing:
            lines.append("| describing function | False | — | — |")
        for label, o in (("orbit search", self.orbit), ("from rest", self.from_rest)):
            if o is None:
                continue
            f = f"{o.frequency_hz:.3f}" if o.sustained else "—"
            a = f"{1e3 * o.amplitude:.2f}" if o.sustained else "—"
            lines.append(f"| {label} ({o.cycles} cycles in {o.duration:g} s) | "
                         f"{o.sustained} | {f} | {a} |")  # fmt: skip
        lines += [
            "",
            "The describing function balances the first harmonic only (the cycle is a "
            "stick-slip relaxation, not a sine: it misplaces it). The orbit search integrates "
            "the simulator's loop from the describing function's orbit (does an attracting "
            "cycle exist?) and from rest (does a run from the speed step reach it?). "
            "Amplitude: half peak-to-peak, as the detector's `limit_cycle_amp`. Both assume "
            "ideal readings and a flat plate (no sensor noise, quantisation or surface).",
            "",
        ]
        return "\n".join(lines)


def predict_limit_cycle(
    config: Config, *, method: str = "orbit", max_duration: float = 60.0
) -> LimitCyclePrediction:
    """Predict the limit cycle of the dead-zone loop of ``config``.

    The continuous loop for a continuous controller, the sampled loop for
    ``controller.sample_rate`` > 0. ``df``: the stable first-harmonic solution
    of lowest frequency (:func:`scanvib.analysis.describing.describing_function`),
    amplitudes of the first harmonic. ``orbit``: the orbit search of
    :func:`scanvib.analysis.orbits.search_orbit` seeded with it, then (if that
    orbit dies) with the strip stretched to g = 2d, and once from rest; the
    first sustained cycle gives the verdict, frequency and amplitude. Each
    search costs at most ``max_duration`` s of orbit time, about 0.05-0.1 s of
    computing per 10 s at dt = 0.1 ms (after the kernels' compilation).

    Parameters
    ----------
    config : Config
        The design. The describing function needs the ``deadzone`` law; for
        another law only the orbit search answers, on a linear plant nothing
        can oscillate.
    method : {'df', 'orbit'}
        See above.
    max_duration : float
        Orbit-time budget of ``orbit``, s (> 0).

    Raises
    ------
    ParameterError
        For an unknown ``method``, a budget ≤ 0, or ``df`` on a friction law
        other than ``deadzone``.

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> p = predict_limit_cycle(PRESETS["paper"], method="df")
    >>> p.sustained, round(p.frequency_hz, 2), p.loop
    (True, 1.49, 'continuous')
    >>> passive = PRESETS["paper"].with_values("controller", kind="passive")
    >>> predict_limit_cycle(passive, max_duration=8.0).sustained
    False
    """
    from scanvib.analysis.orbits import search_orbit, seed_state
    from scanvib.model.loop import initial_state, pack
    from scanvib.sim.limit_cycle import AMP_FLOOR
    from scanvib.sim.preflight import preflight

    if method not in METHODS:
        raise ParameterError(f"method = {method!r} is unknown; allowed: {', '.join(METHODS)}")
    if not (math.isfinite(max_duration) and max_duration > 0):
        raise ParameterError(f"max_duration = {max_duration!r} is out of range; allowed: > 0 s")
    loop = "sampled" if config.controller.sample_rate > 0 else "continuous"
    nan = math.nan
    if config.plant.linear:
        return LimitCyclePrediction(False, nan, nan, nan, method, loop,
                                    note="The linear plant has no dead zone.")  # fmt: skip
    if config.controller.kind not in ("paper", "passive"):  # its steady scan is not modelled here
        why = f"Not searched: controller.kind = {config.controller.kind!r}; allowed: paper, passive"
        return LimitCyclePrediction(False, nan, nan, nan, method, loop, note=why)
    refusal = preflight(config)
    if refusal is not None:
        return LimitCyclePrediction(False, nan, nan, nan, method, loop,
                                    note=f"Not searched: {refusal}")  # fmt: skip
    found: tuple[DescribingFunction, ...] = ()
    if method == "df" or config.plant.friction == "deadzone":  # df refuses another law
        found = tuple(describing_function(config))
    stable = [s for s in found if s.stable]
    if method == "df":
        if not stable:
            return LimitCyclePrediction(False, nan, nan, nan, method, loop, found)
        s = stable[0]
        return LimitCyclePrediction(True, s.frequency_hz, s.speed_error_amplitude,
                                    s.rel_pos_amplitude, method, loop, found)  # fmt: skip
    floor = AMP_FLOOR * abs(config.reference.speed)
    seeds = [seed_state(config, _df_seed(config, stable[0]))] if stable else []
    seeds.append(seed_state(config))  # the strip stretched to g = 2d
    for seed in seeds:
        orbit = search_orbit(config, seed, max_duration=max_duration, floor=floor)
        if orbit.sustained:
            break
    rest = search_orbit(config, initial_state(pack(config)), max_duration=max_duration,
                        floor=floor)  # fmt: skip
    best = orbit if orbit.sustained else rest
    if not best.sustained:
        return LimitCyclePrediction(False, nan, nan, nan, method, loop, found, orbit, rest)
    return LimitCyclePrediction(
        True, best.frequency_hz, best.amplitude, best.rel_pos_amplitude, method, loop,
        found, orbit, rest,
    )  # fmt: skip

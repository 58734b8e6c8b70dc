"""``scanvib export-c``: the sampled controller as portable C99, with test vectors.

:func:`export_c` writes the C of :func:`scanvib.discrete.sampled.design_discrete` (texts in
:mod:`scanvib.export.templates`), ``README.md``, ``manifest.json`` and test vectors: a
closed-loop :func:`scanvib.sim.simulate.simulate` run (:func:`vector_scenario`) replayed
through :class:`scanvib.discrete.controller.Controller`, which must reproduce every u bit for bit.

Saturation must be in the vectors: with ``actuator.u_max = inf`` the export sets u_max
to half the test run's peak |u| (2 digits) and says so; a finite u_max the run does not
reach scales the test run's speed command (an input, not a design constant) up. A u_max
so large that the scaled run would leave ``simulation.divergence_bound`` is refused
(ParameterError naming ``actuator.u_max``), as is one that no sampled run can reach
(:func:`scanvib.sim.preflight.saturation_refusal`, the rule ``simulate`` applies too).

Before it reports success the export replays its own vectors through its C
(:func:`scanvib.export.selfcheck.self_check`: compiled where a C compiler is found, else
emulated in NumPy) in a temporary folder; if they miss the precision's bound nothing is
written and a one-line ParameterError names the rate and precision. float32 updates the
state in delta form with compensation (:mod:`scanvib.export.templates`), which holds its
bound at every sample rate the rule below accepts (measured 1 kHz to 1 MHz: ≤ 2e-5 of u_max).

Sample-rate rule: the one of the simulator,
:func:`scanvib.discrete.sample_rate.check_sample_rate` (ω_max·h
≤ 0.6 and the sampled loop's spectral radius < 1; the paper's ω_max = 368 rad/s needs f_s ≥
613.7 Hz); a warning if one more sample of delay would make the spectral radius ≥ 1. The size
of the vector run is checked (:func:`scanvib.sim.budget.check_run`) before anything else.
"""

from __future__ import annotations

import hashlib
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, replace
from numbers import Real
from pathlib import Path
from typing import Any

import numpy as np

from scanvib.config.params import MEMS_SENSORS, Config
from scanvib.discrete.controller import Controller
from scanvib.discrete.sample_rate import check_sample_rate
from scanvib.discrete.sampled import DiscreteDesign, design_discrete
from scanvib.errors import OutputError, ParameterError, SimulationError
from scanvib.export import templates as tpl
from scanvib.export.selfcheck import refuse, self_check
from scanvib.export.templates import Precision
from scanvib.io.files import batch, csv_text, prepare_dir, provenance, write_json, write_text
from scanvib.rig import sensors
from scanvib.sim.budget import check_run
from scanvib.sim.hybrid import SAMPLE_COLUMNS
from scanvib.sim.simulate import simulate
from scanvib.version import __version__

__all__ = [
    "EXAMPLE",
    "MANIFEST",
    "PRECISIONS",
    "README",
    "VECTORS",
    "VECTOR_COLUMNS",
    "Vectors",
    "check_writable",
    "design_id",
    "export_c",
    "float32_estimate",
    "make_vectors",
    "render_readme",
    "vector_scenario",
    "vectors_text",
]

#: float64: 1e-9 of |u| (floor 1e-3 u_max); float32: 1e-3 of u_max (see float32_estimate),
#: its state updated in delta form with compensation.
PRECISIONS = {
    "float64": Precision("float64", "double", 1e-9, 1e-3),
    "float32": Precision("float32", "float", 1e-3, 1.0, delta=True),
}
VECTORS, README, MANIFEST = "vectors.csv", "README.md", "manifest.json"
VECTOR_COLUMNS = (*SAMPLE_COLUMNS, "fault", "saturated")


def _rate(value: Any) -> float:
    """A sample rate in Hz: a finite number > 0, else ParameterError naming the field."""
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ParameterError(
            f"controller.sample_rate = {value!r} is invalid; allowed: a number > 0 Hz"
        )
    rate = float(value)
    if not (math.isfinite(rate) and rate > 0.0):
        raise ParameterError(
            f"controller.sample_rate = {value!r} is out of range; allowed: finite > 0 Hz"
        )
    return rate


def vector_scenario(config: Config) -> Config:
    """``config`` plus, if it lacks them, MEMS sensors (at the controller's rate, no range), a
    ``random`` plate and a head-accelerometer spike (NaN if spike detection is off) at
    ≤ 40 % of the run; the design is untouched."""
    out = config
    if not config.sensors.enabled:
        # MEMS noise, but no clip level and no stuck check: the design must stay that of
        # ``config``, whose ideal sensors give neither
        # (scanvib.config.sensor_limits.stuck_threshold).
        mems = replace(MEMS_SENSORS, drive_acc_rate=0.0, head_acc_rate=0.0,
                       drive_acc_range=math.inf, head_acc_range=math.inf)  # fmt: skip
        out = replace(out, sensors=replace(mems, seed=config.sensors.seed))
        out = out.with_values("controller", stuck_samples=0)
    if config.surface.profile == "none":
        out = out.with_values("surface", profile="random")
    if config.faults.kind == "none":
        spike, f = config.controller.spike_threshold, config.faults
        out = out.with_values(
            "faults", kind="spike" if math.isfinite(spike) else "nan", signal="head_acc",
            start=min(f.start, 0.4 * config.simulation.duration),
            magnitude=max(f.magnitude, 5.0 * spike) if math.isfinite(spike) else f.magnitude,
        )  # fmt: skip
    return out


@dataclass(frozen=True)
class Vectors:
    """``data`` (:data:`VECTOR_COLUMNS`), the ``offsets`` [drive, head] (m/s²) subtracted,
    the exported ``config`` (u_max maybe set), the ``scenario`` and the ``notes``."""

    config: Config
    scenario: Config
    offsets: np.ndarray
    data: np.ndarray
    notes: tuple[str, ...]

    @property
    def summary(self) -> dict[str, Any]:
        """Counts of the vectors (README, manifest)."""
        d = self.data  # columns: VECTOR_COLUMNS
        return {"samples": d.shape[0], "saturated": int(d[:, -1].sum()),
                "fault_flagged": int(d[:, -2].sum()), "offsets": self.offsets.tolist(),
                "non_finite_inputs": int((~np.isfinite(d[:, 1:4]).all(axis=1)).sum()),
                "peak_abs_u": float(np.max(np.abs(d[:, 5])))}  # fmt: skip


def _run(scenario: Config) -> tuple[np.ndarray, float, float]:
    """The samples of the vector run, its peak |u| and its largest |plant state|."""
    result = simulate(scenario)
    samples = np.asarray(result.samples)  # a sampled run records them
    states = max(float(np.max(np.abs(result[name])))
                 for name in ("drive_pos", "drive_vel", "rel_pos", "rel_vel"))  # fmt: skip
    return samples, float(np.max(np.abs(samples[:, -1]))), states


def _unreachable(u_max: float, speed: float, reach: float, why: str) -> ParameterError:
    """The refusal of a finite u_max the vector run cannot be scaled up to reach."""
    return ParameterError(
        f"actuator.u_max = {u_max:g} cannot be reached by the export's test run: its speed "
        f"command would have to be {speed:.3g} m/s, {why}; allowed: actuator.u_max <= about "
        f"{reach:.2g} (the test run scaled up stays within simulation.divergence_bound), or "
        "inf (the export then picks half the test run's peak |u|)"
    )


def make_vectors(config: Config) -> Vectors:
    """Run the vector scenario of ``config``; replay it through :class:`Controller`."""
    notes: list[str] = []
    scenario = vector_scenario(config)
    samples, peak, states = _run(scenario)
    u_max = config.actuator.u_max
    if not math.isfinite(u_max):
        u_max = float(f"{0.5 * peak:.2g}")
        config, scenario = (c.with_values("actuator", u_max=u_max) for c in (config, scenario))
        notes.append(f"actuator.u_max was inf: exported with u_max = {u_max:g}, half the test "
                     f"run's peak |u| {peak:.3g} (set it: --set actuator.u_max=U)")  # fmt: skip
        samples, peak, _ = _run(scenario)
    elif peak < u_max and config.controller.kind != "passive":
        scale = 2.0 * u_max / peak
        speed = scenario.reference.speed * scale
        # The loop is linear but for bounded terms (friction, plate): its states scale with
        # the speed command, so the scaled run stays in the bound while scale·states does.
        bound = scenario.simulation.divergence_bound
        reach = 0.5 * peak * bound / states if states > 0 else math.inf
        if u_max > reach:
            raise _unreachable(u_max, speed, reach, "at which it would leave the bound")
        scenario = scenario.with_values("reference", speed=speed)
        notes.append(f"the test run commands {speed:.4g} m/s to reach u_max = {u_max:g}")
        try:
            samples, peak, _ = _run(scenario)
        except SimulationError as exc:
            raise _unreachable(u_max, speed, reach, f"at which it diverges ({exc})") from None
    design = design_discrete(config)
    if design_id(design) != design_id(design_discrete(scenario)):  # pragma: no cover
        raise AssertionError("the vector scenario changed the design")
    ctrl = Controller(design)
    rate, duration = config.controller.sample_rate, scenario.simulation.duration
    ctrl.offsets[:] = sensors.build(scenario.sensors, rate, duration).offsets
    trace = ctrl.trace(samples[:, 1:5], states=False)  # columns vel, acc, head, command
    differ = np.flatnonzero(trace.u != samples[:, 5])
    if differ.size:  # pragma: no cover - one implementation
        t = samples[differ[0], 0]
        raise AssertionError(f"the Controller replay differs from the run at t = {t}")
    flags = trace.fault.astype(float)
    data = np.column_stack([samples, flags, np.abs(samples[:, -1]) == design.u_max])
    return Vectors(config, scenario, ctrl.offsets.copy(), data, tuple(notes))


def design_id(d: DiscreteDesign) -> str:
    """16 hex digits of a SHA-256 over every constant of the design."""
    scalars = [d.period, d.u_max, d.rate_max, d.spike, d.initial_u, d.anti_windup, d.stuck,
               d.recover, d.monitor]  # fmt: skip
    arrays = (d.Ad, d.Bd, d.Cu, d.Du, d.Fu, d.clip, scalars)
    return hashlib.sha256(b"".join(np.asarray(x, "<f8").tobytes() for x in arrays)).hexdigest()[:16]


def vectors_text(v: Vectors, ident: str) -> str:
    """``vectors.csv``: comment lines (design id, offsets), the header, ``%.17g`` rows."""
    return (
        f"# scanvib {__version__} export-c test vectors; replay: ./test_vectors {VECTORS}\n"
        f"# design_id {ident}\n"
        f"# offsets drive_acc={v.offsets[0]:.17g} head_acc={v.offsets[1]:.17g}\n"
        "# u: Python's output; fault: fallback active after the step; saturated: |u| = u_max\n"
    ) + csv_text(VECTOR_COLUMNS, v.data)


def check_writable(path: str | Path) -> None:
    """OutputError unless ``path`` is, or can be made, a writable folder; makes nothing."""
    path = probe = Path(path)
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    why = "permission denied" if probe.is_dir() else f"{str(probe)!r} is not a folder"
    if not (probe.is_dir() and os.access(probe, os.W_OK | os.X_OK)):
        raise OutputError(f"output folder {str(path)!r} is not writable: {why}")


def export_c(
    config: Config,
    out: str | Path,
    *,
    sample_rate: float | None = None,
    precision: str = "float64",
    warn: Callable[[str], None] | None = None,
    compiler: str | None = "auto",
) -> tuple[list[Path], Vectors]:
    """Check the inputs, make the vectors, check the C on them, then write every file.

    Writes ``scanvib_ctrl.h``, ``scanvib_ctrl.c``, ``test_vectors.c``,
    ``vectors.csv``, ``README.md`` and ``manifest.json`` into ``out``.

    Parameters
    ----------
    config : Config
        Design and plant (``controller.sample_rate`` is replaced by ``sample_rate``).
    out : str or pathlib.Path
        Output folder (made if needed; files of the same names are replaced).
    sample_rate : float, optional
        Controller sample rate f_s, Hz (None: the configuration's).
    precision : {'float64', 'float32'}
        The C type of every signal and constant.
    warn : callable, optional
        Receives the sample-rate warning, if any.
    compiler : str or None
        C compiler of the self-check: ``"auto"`` (``$CC``, gcc, cc or clang, the first
        found), a name or path, or None: emulate the C in NumPy.

    Returns
    -------
    files, vectors : list of pathlib.Path, Vectors

    Raises
    ------
    ScanvibError
        ParameterError (bad or too low sample rate, naming
        ``controller.sample_rate``), OutputError (folder not writable), both
        before anything is written; SimulationError if the vector run diverges;
        ParameterError naming ``controller.sample_rate`` and ``precision`` if the C
        misses its own vectors (nothing is written).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from scanvib.config.params import PRESETS
    >>> config = PRESETS["mems"].with_values("simulation", duration=0.5, window_start=0.2)
    >>> files, vectors = export_c(config, pathlib.Path(tempfile.mkdtemp()) / "ctrl",
    ...                           sample_rate=1000.0)
    >>> sorted(f.name for f in files)  # doctest: +NORMALIZE_WHITESPACE
    ['README.md', 'manifest.json', 'scanvib_ctrl.c', 'scanvib_ctrl.h', 'test_vectors.c',
     'vectors.csv']
    >>> vectors.summary["samples"]
    500
    >>> export_c(config, "ctrl", sample_rate=-1.0)
    Traceback (most recent call last):
    ...
    scanvib.errors.ParameterError: controller.sample_rate = -1.0 is out of range; ...
    """
    if precision not in PRECISIONS:
        raise ParameterError(f"precision {precision!r} is invalid; allowed: float64, float32")
    if sample_rate is None and config.controller.sample_rate <= 0:
        raise ParameterError(
            "controller.sample_rate = 0 (continuous) cannot be exported; allowed: > 0 Hz"
        )
    rate = _rate(config.controller.sample_rate if sample_rate is None else sample_rate)
    config = config.with_values("controller", sample_rate=rate)
    check_run(vector_scenario(config), what=f"controller.sample_rate = {rate:g} Hz")
    rate_check = check_sample_rate(config)
    check_writable(out)
    if rate_check["warning"] and warn is not None:
        warn(rate_check["warning"])
    v = make_vectors(config)
    design, prec = design_discrete(v.config), PRECISIONS[precision]
    ident = design_id(design)  # the same for both precisions
    info = {"version": __version__, "design_id": ident, "bt_mt": f"{config.plant.bt_mt:g}",
            "u_floor": tpl.literal(prec.floor * design.u_max, False)}  # fmt: skip
    texts = tpl.render_c(design, prec, info)
    texts[VECTORS] = vectors_text(v, ident)
    check, why = self_check(texts, design, prec, (VECTORS, v.data, v.offsets), compiler)
    estimate = float(float32_estimate(v, design))
    refuse(check, prec, rate)
    if prec.delta and estimate > prec.tolerance and warn is not None:
        warn(f"the a-priori float32 error {estimate:.3g} of u_max (a first-order rounding "
             f"model, all roundings of one sign) is over the bound {prec.tolerance:g}; the "
             f"vectors pass with {check.max_error:.3g}")  # fmt: skip
    info["estimate"] = f"{estimate:.2g}"
    info["self_check"] = (
        f"{check.method}{f' ({why})' if why else ''}: max error {check.max_error:.3g}, "
        f"fault-flag mismatches {check.mismatches}"
    )
    texts[README] = render_readme(v, design, prec, info, rate_check)
    manifest = provenance(
        v.config, command="scanvib export-c", precision=prec.name, design_id=ident,
        sample_rate_hz=rate, tolerance=prec.tolerance, u_floor=prec.floor * design.u_max,
        error_definition=tpl.ERROR_DEFINITION, sample_rate_check=rate_check,
        vectors=v.summary, vector_scenario=v.scenario.to_dict(), notes=list(v.notes),
        float32_error_estimate=estimate, multiply_adds=tpl.MULTIPLY_ADDS,
        state_update="delta form, compensated" if prec.delta else "A_d c + B_d m",
        self_check={**check.to_dict(), "emulated_because": why},
        sha256={name: hashlib.sha256(text.encode()).hexdigest() for name, text in texts.items()},
    )  # fmt: skip
    folder = prepare_dir(out)
    with batch():  # the 7 files renamed together at the end: a failed export leaves none
        written = [write_text(folder / name, text) for name, text in texts.items()]
        written.append(write_json(folder / MANIFEST, manifest))
    return written, v


def float32_estimate(v: Vectors, d: DiscreteDesign) -> float:
    """A-priori float32 error of u / u_max of the delta form, a first-order rounding model.

    Every rounding of a step errs by ε = 2⁻²⁴ of its term: the readings, the constants,
    the products of the increment (|A_d − I| |c| + |B_d| |m|) and of the output row. The
    increment errors, all of one sign, run through the state recursion of A_d along the
    vector run (its float64 states c[k]); the estimate is the largest error of u they and
    the output row's make, over u_max. The compensated update stores c to ~ε², so its
    rounding is left out; A_d's own (direct form: ε/(1 − λ) at a slow pole λ, growing
    with the sample rate) is gone with A_d − I.
    """
    eps = 2.0**-24
    ctrl = Controller(d)
    ctrl.offsets[:] = v.offsets
    c = np.abs(ctrl.trace(v.data[:, 1:5]).c)
    m = np.abs(np.nan_to_num(v.data[:, 1:5], nan=0.0, posinf=0.0, neginf=0.0))
    inject = eps * (c @ np.abs(d.Ad - np.eye(d.Ad.shape[0])).T + m @ np.abs(d.Bd).T)
    direct = eps * (c @ np.abs(d.Cu) + m @ np.abs(d.Du))
    cu, err, worst = np.abs(d.Cu), np.zeros(d.Ad.shape[0]), 0.0
    for k in range(c.shape[0]):
        worst = max(worst, direct[k] + float(cu @ np.abs(err)))
        err = d.Ad @ err + inject[k]
    return worst / d.u_max


EXAMPLE = """\
```c
#include "scanvib_ctrl.h"
static scanvib_ctrl_state ctrl; /* the application owns the state; board_* are yours */
void app_start(void) {          /* with the drive at rest: 0.5 s of readings */
    static scanvib_real drive[500], head[500];
    size_t k;
    scanvib_ctrl_init(&ctrl);
    for (k = 0; k < 500; ++k, board_wait_tick()) {
        drive[k] = board_drive_acc();
        head[k] = board_head_acc();
    }
    scanvib_ctrl_calibrate(&ctrl, drive, head, 500);
    board_timer_start(SCANVIB_CTRL_SAMPLE_RATE_HZ);
}
void TIMER_IRQHandler(void) { /* every SCANVIB_CTRL_PERIOD_S */
    board_timer_clear();
    board_motor_set(scanvib_ctrl_step(&ctrl, board_encoder_velocity(), board_drive_acc(),
                                      board_head_acc(), board_speed_command()));
    board_fault_led(scanvib_ctrl_fault(&ctrl));
}
```"""


def render_readme(
    v: Vectors, design: DiscreteDesign, prec: Precision, info: dict[str, str],
    check: dict[str, Any],
) -> str:  # fmt: skip
    """``README.md``: the design, units, call order, timing, an interrupt, verification
    (``info``: version, design_id, bt_mt; estimate, self_check as text)."""
    c, a, r, s = v.config.controller, v.config.actuator, v.config.reference, v.summary
    f, h, on = v.scenario.faults, design.period, ("off", "on")
    adds = f" and {tpl.COMPENSATED_ADDS} adds (the compensated update)" if prec.delta else ""
    fast = " and reorders the compensated sum" if prec.delta else ""
    bits = {
        "float64": "Double precision does Python's operations in Python's order: the outputs "
        "agree to the last bit (FMA contraction off: `-ffp-contract=off`, gcc's `-std=c99` "
        "default).",
        "float32": "Single precision, in delta form: c[k+1] = c[k] + ((A_d − I) c[k] + "
        "B_d m[k]), A_d − I stored and the sum compensated (Kahan; `c_low` in the state). "
        "A_d itself would round its slowest pole λ to 24 bits, an error ε/(1 − λ) that "
        "grows with the sample rate. What is left is the rounding of readings, constants "
        "and products (ε = 6e-8 each): a first-order model gives "
        f"{info['estimate']} of u_max here; the bound is {prec.tolerance:g} of u_max.",
    }[prec.name]
    return f"""# scanvib sampled controller in C ({prec.name})

Generated by `scanvib export-c` (scanvib {info["version"]}), design id `{info["design_id"]}`;
parameters, test scenario and file hashes: `manifest.json`. Do not edit; re-export.

**Design.** f_s = {c.sample_rate:g} Hz (h = {h:g} s); α = {c.alpha:g} 1/s, β = {c.beta:g} 1/s,
T = {c.T:g} s, feed-forward {on[c.feedforward]}; reference ω = {r.omega:g} rad/s, ξ = {r.xi:g};
u_max = {a.u_max:g}, rate limit {a.rate_max:g} /s, anti-windup {on[a.anti_windup]}; faults:
spike {c.spike_threshold:g} m/s², stuck {design.stuck or "off"}, recover {c.recover_samples}.

**Units** (SI). `scanvib_ctrl_step` takes `drive_vel` m/s (encoder), `drive_acc`, `head_acc`
m/s² (raw accelerometer readings, offsets included; NaN: missing) and `command` m/s (speed
command V_cmd; the reference filter runs inside); u is in motor input units (b_t/m_t =
{info["bt_mt"]} m/s² per unit).

**Call order.** (1) `scanvib_ctrl_init(&s)`. (2) At standstill, n readings per
accelerometer (e.g. 0.5 s) into `scanvib_ctrl_calibrate(&s, drive, head, n)`, or stored
offsets into `scanvib_ctrl_set_offsets`. (3) `scanvib_ctrl_step` once every h = {h:g} s with
that tick's readings; apply u at once ({"one sample of delay is" if c.delay else "no delay"}
designed in). (4) `scanvib_ctrl_fault(&s)` is 1 while the fallback runs (estimator and u_c
held, u = velocity-matched feed-forward of the reference) until {c.recover_samples} healthy
samples in a row. (5) `scanvib_ctrl_reset(&s)` before a new scan (keeps the offsets).

**Timing.** A step is {tpl.MULTIPLY_ADDS} multiply-adds{adds}, ~16 compares, 5 `isfinite`, 3 `fabs`
whatever the data, no allocation; `./test_vectors vectors.csv 1000` prints its cost on the
machine that runs it. Fastest closed-loop pole × h = {check["max_pole_times_h"]:.3g} (limit
{check["limit"]}); sampled-loop spectral radius {check["spectral_radius"]:.6f}, with one more
sample of delay {check["spectral_radius_one_more_delay"]:.6f}.

**Example**: the step in a {c.sample_rate:g} Hz timer interrupt.

{EXAMPLE}

**Verify** with any C99 compiler (not with `-ffast-math`, which breaks the NaN checks{fast}):

    cc -std=c99 -O2 -o test_vectors test_vectors.c scanvib_ctrl.c -lm
    ./test_vectors vectors.csv

PASS (exit 0): every u of the {s["samples"]} vectors is within {prec.tolerance:g} of Python's,
error {tpl.ERROR_DEFINITION}, u_floor = {prec.floor:g} u_max, and every fault flag matches. The
vectors are a closed-loop run with MEMS sensor noise, a `{v.scenario.surface.profile}` plate,
saturation ({s["saturated"]} samples at ±u_max) and a `{f.kind}` fault on `{f.signal}` at
{f.start:g} s ({s["fault_flagged"]} samples in fallback). {bits} `scanvib export-c` ran
this check before it wrote these files: {info["self_check"]}.
"""

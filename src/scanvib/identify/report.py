"""Outputs of ``scanvib identify``: the parameter TOML and the fit report.

:func:`params_toml` is the full configuration (every section, as
``scanvib config`` prints it) with the identified ``[plant]``, so the file
works as ``--config`` for ``simulate``, ``analyze``, ``tune`` and every
other command. :func:`write_report` writes, into a folder:

* ``report.md``: the parameter table (each stage's estimate and the final
  one with its 95 % interval), the sensor calibration, goodness of fit and
  notes;
* ``overlay.png``: measured and fitted relative acceleration, a zoom with
  the free run from rest, and the residual;
* ``psd.png``: Welch PSD of the measured and fitted signals with the fitted
  mode and the raw PSD peak marked;
* ``residuals.png``: the distribution of the residual against the noise;
* ``identify.json``: the summary with provenance (version, every parameter).

File names and notes are escaped (:func:`scanvib.gateway.text.printable`): a
control character in a log's name never reaches the report raw.
"""

from __future__ import annotations

import json
import math
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w
from scipy import signal

from scanvib.config.sources import apply, preset
from scanvib.errors import ScanvibError
from scanvib.gateway.reading import parse_toml
from scanvib.gateway.text import printable
from scanvib.identify.base import IdentifyError
from scanvib.identify.pipeline import Identification
from scanvib.io.files import batch, prepare_dir, provenance, write_json, write_text

#: Unit of each plant ratio.
UNITS = {"bt_mt": "m/s² per input unit", "ct_mt": "1/s", "ks_ms": "1/s²", "cs_ms": "1/s",
         "d": "m/s²"}  # fmt: skip


def _comment(text: str) -> str:
    """``text`` safe inside a TOML comment: one line, printable ASCII (JSON escapes)."""
    return json.dumps(text)[1:-1]


def params_toml(result: Identification) -> str:
    """The configuration TOML with the identified plant and a comment header.

    The body is one dict, the keys of the identified configuration that take
    effect (:func:`scanvib.config.effect.effective_dict`; ``scanvib config`` lists
    the others), written by ``tomli_w``, so every section appears once and
    no key is refused as ineffective when the file is loaded. The header is
    comments only, with file names escaped (a newline in a name cannot start
    a table). The text is read back, rebuilt on the ``paper`` preset with
    every key counted as set (stricter than :func:`scanvib.config.sources.build`,
    which counts only keys that change the preset) and compared with the
    identified configuration before it is returned, so a file that scanvib
    cannot load is never written.

    Raises
    ------
    IdentifyError
        If the text does not load back as the identified configuration.
    """
    from scanvib.config.effect import check_settings, effective_dict

    e = result.estimates
    logs = ", ".join(g.source for g in result.logs)
    lines = [
        f"# scanvib identify, {datetime.now(UTC).strftime('%Y-%m-%d %H:%M UTC')}",
        f"# logs: {_comment(logs)}",
        *(f"# {n} = {e[n].value:.6g} ± {e[n].half_width:.2g} (95 %)" for n in e),
        "",
    ]
    body = effective_dict(result.config)
    text = "\n".join(lines) + tomli_w.dumps(body)
    try:
        data = parse_toml(text, what="the identified configuration")
        back = apply(preset("paper"), data)
        check_settings(back, [f"{s}.{k}" for s, entries in data.items() for k in entries])
    except ScanvibError as exc:
        raise IdentifyError(f"the identified configuration does not load back: {exc}") from None
    if effective_dict(back) != body:
        raise IdentifyError("the identified configuration does not load back unchanged")
    return text


def _fmt(est: dict[str, Any] | None) -> str:
    if not est:
        return "—"
    lo, hi = est["ci95"]
    half = 0.5 * (hi - lo)
    return f"{est['value']:.5g} ± {half:.2g}" if math.isfinite(half) else f"{est['value']:.5g}"


def _zoom(measured: np.ndarray, rate: float) -> slice:
    """A 2 s window around the strongest oscillation."""
    i = int(np.argmax(np.abs(measured)))
    half = round(rate)
    lo = max(0, i - half // 2)
    return slice(lo, min(measured.size, lo + 2 * half))


def write_report(result: Identification, out: str | Path) -> list[Path]:
    """Write the report files into ``out`` (see the module docstring); returns the paths."""
    out = prepare_dir(out)
    with batch():  # renamed into place together: a failure keeps an older report whole
        return _write_files(result, out)


def _write_files(result: Identification, out: Path) -> list[Path]:
    """The files of :func:`write_report`, written into the existing folder ``out``."""
    from scanvib.io.figures import Panel, Series, panel_plot

    fit, log = result.fit, result.logs[0]
    t = log.t - log.t[0]
    meas, model, mask = fit.measured[0], fit.model[0], fit.masks[0]
    free = result.free_run[0]["model"]
    z = _zoom(np.where(mask, meas, 0.0), log.rate)
    written = [
        panel_plot(out / "overlay.png", [
            Panel([Series(t, meas, "measured", "-"), Series(t, model, "fitted (shooting)", "-")],
                  "rel. acceleration  [m/s²]"),
            Panel([Series(t[z], meas[z], "measured", "-"), Series(t[z], model[z], "fitted", "-"),
                   Series(t[z], free[z], "free run from rest", "--")], "zoom  [m/s²]"),
            Panel([Series(t, np.where(mask, meas - model, np.nan), "measured − fitted", "-")],
                  "residual  [m/s²]"),
        ], xlabel="t  [s]", title=f"Relative acceleration: {printable(Path(log.source).name)}"),
    ]  # fmt: skip
    nper = min(log.n, int(2 ** math.floor(math.log2(8.0 * log.rate))))
    f, p_meas = signal.welch(meas - meas.mean(), fs=log.rate, nperseg=nper)
    _, p_model = signal.welch(model - model.mean(), fs=log.rate, nperseg=nper)
    f_fit = math.sqrt(fit.theta["ks_ms"].value) / (2.0 * math.pi)
    keep = (f > 0) & (f <= 10.0 * f_fit)
    written.append(panel_plot(out / "psd.png", [
        Panel([Series(f[keep], p_meas[keep], "measured", "-"),
               Series(f[keep], p_model[keep], "fitted model", "--")], "PSD  [(m/s²)²/Hz]",
              logy=True, logx=True, vlines=[(f_fit, f"fitted mode {f_fit:.4g} Hz"),
                                            (result.spectrum["f_peak_hz"], "PSD peak")]),
    ], xlabel="f  [Hz]", title="Welch PSD of the relative acceleration"))  # fmt: skip
    res = np.concatenate([(m - s)[k] for m, s, k in zip(fit.measured, fit.model, fit.masks,
                                                         strict=True)])  # fmt: skip
    density, edges = np.histogram(res, bins=80, density=True)
    mid = 0.5 * (edges[1:] + edges[:-1])
    noise = np.exp(-0.5 * (mid / fit.sigma_rel) ** 2) / (fit.sigma_rel * math.sqrt(2.0 * math.pi))
    written.append(panel_plot(out / "residuals.png", [
        Panel([Series(mid, density, "measured − fitted", "-"),
               Series(mid, noise, f"noise alone, N(0, {fit.sigma_rel:.3g}²)", "--")],
              "density  [1/(m/s²)]"),
    ], xlabel="residual  [m/s²]",
        title=f"Residual: RMS {fit.rms:.4g} m/s², noise σ {fit.sigma_rel:.4g} m/s²"))  # fmt: skip
    summary = result.summary()
    files = [str(p) for p in written] + [str(out / "report.md"), str(out / "identify.json")]
    write_json(out / "identify.json", provenance(result.config, identification=summary,
                                                 files=files))  # fmt: skip
    write_text(out / "report.md", _markdown(result, summary))
    return [*written, out / "report.md", out / "identify.json"]


def _markdown(result: Identification, summary: dict[str, Any]) -> str:
    fit, drive = result.fit, result.drive
    lines = ["# Plant identification", "", "Logs:", ""]
    lines += [f"- `{printable(g['file'])}`: {g['samples']} samples at {g['rate_hz']:.6g} Hz"
              + (f" (resampled; steps varied by {100 * g['jitter']:.3g} %)" if g["jitter"] else "")
              for g in summary["logs"]]  # fmt: skip
    lines += ["", "## Parameters (95 % intervals)", "",
              "| parameter | unit | drive, Eq. (1) | Welch PSD | ring-down | **final** (fit) |",
              "|---|---|---|---|---|---|"]  # fmt: skip
    for row in summary["parameters"]:
        st = row["stages"]
        lines.append(
            f"| `{row['parameter']}` | {UNITS[row['parameter']]} "
            f"| {_fmt(st.get('drive (Eq. 1)'))} | {_fmt(st.get('Welch PSD'))} "
            f"| {_fmt(st.get('ring-down'))} | **{_fmt(row['final'])}** |"
        )
    cal = drive.calibrations
    lines += [
        "", "The Welch estimates are spectral only: the dead zone lowers the apparent",
        "frequency of small oscillations and the resolution bounds the width, so they",
        "are shown for comparison. The final intervals combine the fit's cluster-robust",
        "standard error with its distance to the independent drive or ring-down estimate",
        "(a model-error term); see `scanvib.identify.pipeline`.", "",
        "## Sensors", "",
        f"- input delay: {drive.delay} samples",
        *(f"- log {i + 1}: drive accelerometer offset {c.drive_offset:+.4g} m/s², scale error "
          f"{100 * c.drive_scale:+.3g} %; head accelerometer offset {c.head_offset:+.4g} m/s² "
          f"(from {c.standstill} standstill samples)" for i, c in enumerate(cal)),
        f"- head accelerometer gain (fitted): {fit.gain.value:.4f} ± {fit.gain.half_width:.2g}",
        "", "## Goodness of fit", "",
        f"- residual RMS {fit.rms:.4g} m/s² against a noise σ of {fit.sigma_rel:.4g} m/s² "
        f"(ratio {fit.rms / fit.sigma_rel:.3f}); R² = {fit.r2:.4f}; NRMSE = {fit.nrmse:.4f}",
        f"- {fit.segments} shooting segments, {fit.iterations} outer iterations, "
        f"{fit.evaluations} log simulations ({fit.message})",
        "- free run of the fitted plant over the whole log from rest: NRMSE "
        + ", ".join(f"{r['nrmse']:.3f}" for r in result.free_run)
        + " (with a dead zone, runs from rest drift apart after a few seconds even with exact "
        "parameters, because where the head stops in the band decides the next cycles; "
        "the zoom in `overlay.png` shows the waveform)",
        "", "## Notes", "",
        *([f"- {printable(n)}" for n in result.notes] or ["- none"]),
        "", "Figures: `overlay.png`, `psd.png`, `residuals.png`; data: `identify.json`.", "",
    ]  # fmt: skip
    return "\n".join(lines)

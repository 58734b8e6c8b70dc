"""Commands for a real rig: design, testplan, identify, replay."""

from __future__ import annotations

import argparse
import time

from scanvib.cli.common import (
    assembled_from_args,
    config_from_args,
    json_line,
    outputs_for,
    say,
    warn,
)
from scanvib.config.effect import check_settings
from scanvib.errors import ParameterError

__all__ = ["cmd_design", "cmd_identify", "cmd_replay", "cmd_testplan", "parse_offsets"]


def cmd_design(args: argparse.Namespace) -> int:
    from scanvib.config.sources import to_toml
    from scanvib.discrete.sample_rate import sample_rate_rule
    from scanvib.io.files import write_text
    from scanvib.suite import SUITE_BASE
    from scanvib.tuning.design import DESIGN_SETS, design_config
    from scanvib.version import __version__

    built = assembled_from_args(args, SUITE_BASE)
    config, explicit = built.config, set(built.explicit)
    check_settings(config, explicit & DESIGN_SETS, fixed=DESIGN_SETS,
                   fixed_why="scanvib design chooses it")  # fmt: skip
    outputs_for(args, config).file("--out", args.out)  # checked before the design is computed
    designed = design_config(config)
    check_settings(designed, explicit - DESIGN_SETS)  # what counts is the designed controller's
    rule = sample_rate_rule(designed)
    slowest = rule["max_real_part"]  # of the continuous loop
    w = designed.design
    header = (
        f"# scanvib {__version__} design: the rig controller (controller.kind = 'rig') for this\n"
        "# rig, weights by the rule of scanvib.tuning.design; run it with\n"
        "#   scanvib simulate --config THIS_FILE\n"
        f"# closed loop: slowest pole Re p = {slowest:.4g} 1/s; sampled at "
        f"{designed.controller.sample_rate:g} Hz, spectral radius {rule['spectral_radius']:.6g}\n\n"
    )
    write_text(args.out, header + to_toml(designed))
    print(json_line({"out": args.out, "ref_omega": w.ref_omega,
                     "speed_bandwidth": w.speed_bandwidth, "damping": w.damping,
                     "centring": w.centring, "estimator_time": w.estimator_time,
                     "offset_tracking": designed.controller.offset_tracking,
                     "slowest_pole": slowest, "spectral_radius": rule["spectral_radius"],
                     "min_rate_hz": rule["min_rate_hz"]}))  # fmt: skip
    return 0


def cmd_testplan(args: argparse.Namespace) -> int:
    import numpy as np

    from scanvib.cli.parsing import parse_band
    from scanvib.identify.testplan import DEFAULT_BAND, make_plan
    from scanvib.io.files import provenance, sidecar_path, write_csv, write_json

    built = assembled_from_args(args)
    check_settings(built.config, built.explicit)
    config = built.config
    # The plan is 30 s long unless the user asked for a length (flag, --set or file).
    duration = config.simulation.duration if "simulation.duration" in built.explicit else 30.0
    band = parse_band(args.band) if args.band is not None else DEFAULT_BAND
    outputs_for(args, config).file("--out", args.out, sidecar=True)
    plan = make_plan(config, u_max=args.u_max, speed_max=args.speed_max, duration=duration,
                     rate=args.rate, band=band, acc_max=args.acc_max)  # fmt: skip
    write_csv(args.out, ("t", "u"), np.column_stack([plan.t, plan.u]))
    info = plan.summary()
    ran = config.with_values(
        "simulation", duration=duration, window_start=min(config.simulation.window_start,
                                                          0.5 * duration)
    )  # fmt: skip
    write_json(sidecar_path(args.out), provenance(ran, plan=info, data=args.out))
    for part in info["parts"]:
        print(f"{part['start_s']:8.3f} .. {part['end_s']:8.3f} s  {part['name']}")
    lo, hi = info["predicted_travel_m"]
    say(f"wrote {args.out}: {info['samples']} samples at {plan.limits['rate_hz']:g} Hz; "
          f"predicted peak speed {info['predicted_peak_speed_m_s']:.4g} m/s, travel "
          f"{lo * 1e3:.1f} .. {hi * 1e3:.1f} mm, peak |u| {info['peak_input']:.4g}")  # fmt: skip
    return 0


def cmd_identify(args: argparse.Namespace) -> int:
    from scanvib.identify.logs import parse_columns, read_log
    from scanvib.identify.pipeline import identify
    from scanvib.identify.report import params_toml, write_report
    from scanvib.io.files import prepare_dir, write_text

    config = config_from_args(args)
    columns = parse_columns(args.columns)
    outputs = outputs_for(args, config, *(("a log", path) for path in args.logs))
    outputs.file("--out", args.out)
    if args.report is not None:
        outputs.folder("--report", args.report)
    logs = [read_log(path, columns, warn=warn) for path in args.logs]
    start = time.perf_counter()
    result = identify(logs, config)
    toml_text = params_toml(result)
    if args.report is not None:
        prepare_dir(args.report)
    write_text(args.out, toml_text)
    written = write_report(result, args.report) if args.report is not None else []
    for name, est in result.estimates.items():
        print(f"{name:<6} = {est.value:.6g} ± {est.half_width:.2g} (95 %)")
    for note in result.notes:
        say(f"note: {note}")
    fit = result.fit
    print(f"fit: residual RMS {fit.rms:.4g} m/s² (noise {fit.sigma_rel:.4g}), R² {fit.r2:.4f}")
    say(f"wrote {args.out}" + (f" and {len(written)} files to {args.report}" if written else "")
          + f" in {time.perf_counter() - start:.1f} s")  # fmt: skip
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    from scanvib.identify.logs import parse_columns, read_log
    from scanvib.identify.replay import REPLAY_COLUMNS, replay
    from scanvib.io.files import provenance, sidecar_path, write_csv, write_json

    config = config_from_args(args)
    columns = parse_columns(args.columns)
    outputs_for(args, config, ("the log", args.log)).file("--out", args.out, sidecar=True)
    offsets = parse_offsets(args.offsets) if args.offsets is not None else None
    log = read_log(args.log, columns, warn=warn)
    table, summary = replay(config, log, warn=warn, offsets=offsets)
    write_csv(args.out, REPLAY_COLUMNS, table)
    write_json(sidecar_path(args.out), provenance(config, replay=summary, log=args.log,
                                                  data=args.out))  # fmt: skip
    print(json_line(summary))
    return 0


def parse_offsets(text: str) -> tuple[float, float]:
    """``"0.49,-0.49"`` → the accelerometer offsets (drive, head) in m/s²."""
    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        drive, head = (float(p) for p in parts)
    except ValueError:
        raise ParameterError(
            f"replay --offsets {text!r} is invalid; allowed: DRIVE,HEAD, two numbers in m/s²"
        ) from None
    return drive, head

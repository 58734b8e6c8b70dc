"""Commands that run or analyse one configuration: config, simulate, paper, analyze, sweep, tune."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from scanvib.cli.common import assembled_from_args, config_from_args, json_line, outputs_for, warn
from scanvib.config.effect import check_settings
from scanvib.config.sources import to_toml
from scanvib.errors import ConfigError, ScanvibError

__all__ = ["cmd_analyze", "cmd_config", "cmd_paper", "cmd_simulate", "cmd_sweep", "cmd_tune"]


def cmd_config(args: argparse.Namespace) -> int:
    sys.stdout.write(to_toml(config_from_args(args)))
    return 0


def cmd_paper(args: argparse.Namespace) -> int:
    from scanvib.io.files import prepare_dir
    from scanvib.studies.paper import STUDY_SETS, check_study, run_study, write_study

    config = config_from_args(
        args, fixed=STUDY_SETS, fixed_why="the paper study sets it for each of its runs"
    )
    check_study(config)
    outputs_for(args, config).folder("--out", args.out)
    prepare_dir(args.out)
    start = time.perf_counter()
    study = run_study(config)
    written = write_study(study, config, args.out)
    for claim in study.claims:
        print(f"[{'ok' if claim.holds else 'FAILED'}] {claim.text}  ({claim.measured})")
    print(f"wrote {len(written)} files to {args.out} in {time.perf_counter() - start:.2f} s")
    return 0


def cmd_analyze(args: argparse.Namespace) -> int:
    from scanvib.analysis.maps import default_grids
    from scanvib.analysis.report import analyze
    from scanvib.analysis.theorem1 import DEFAULT_BETA_RANGE
    from scanvib.cli.parsing import parse_beta_range, parse_map_grid, parse_weight
    from scanvib.io.files import prepare_dir, provenance, write_json

    # Validate every input before touching the file system.
    config = config_from_args(args)
    defaults = default_grids()
    grids = {
        name: parse_map_grid(name, text) if (text := getattr(args, f"{name}_grid")) else grid
        for name, grid in defaults.items()
    }
    beta_range = parse_beta_range(args.beta_range) if args.beta_range else DEFAULT_BETA_RANGE
    q_beta = parse_weight(args.q_beta, 2, "Q_beta") if args.q_beta else None
    q_z = parse_weight(args.q_z, 4, "Q_z") if args.q_z else None
    outputs = outputs_for(args, config)
    json_path = args.json
    if args.out is not None:
        default_json = str(Path(args.out) / "analysis.json")
        outputs.folder("--out", args.out, companions=[default_json])
        json_path = default_json if json_path is None else json_path
    if json_path is not None:
        outputs.file("--json", json_path)
    if args.out is not None:
        prepare_dir(args.out)
    result = analyze(config, beta_range=beta_range, Q_beta=q_beta, Q_z=q_z)
    analysis = result.to_dict()
    if args.out is not None:
        written, maps = result.write(args.out, grids)
        analysis["stability_maps"] = [m.to_dict() for m in maps]
        analysis["files"] = [str(p) for p in written]
    if json_path is not None:
        write_json(json_path, provenance(config, **analysis))
    else:
        print(json.dumps(provenance(config, **analysis), indent=2, default=str))
        return 0
    dom, m, t1 = analysis["dominant_pole"], analysis["margins"], analysis["theorem1"]
    print(f"stable: {analysis['stable']} (max Re p = {analysis['max_real_part']:.4g} 1/s)")
    print(f"dominant pole: {dom['re']:.4g}{dom['im']:+.4g}j rad/s, damping {dom['damping']:.3g}")
    if m is not None:
        gm = (
            f"{m['gain_margin_db']:.4g} dB at {m['phase_crossover_rad_s']:.4g} rad/s"
            if m["phase_crossover_rad_s"] == m["phase_crossover_rad_s"]  # not NaN
            else "infinite (no phase crossover)"
        )
        print(
            f"margins: phase {m['phase_margin_deg']:.4g} deg at {m['gain_crossover_rad_s']:.4g} "
            f"rad/s, gain {gm}"
        )
    print(f"G_s stable (Routh-Hurwitz): {analysis['gs_stable']}")
    print(f"Theorem 1 sufficient conditions hold: {t1['holds']}; minimal beta {t1['minimal_beta']}")
    print(
        f"wrote {json_path}"
        + (f" and {len(analysis['files'])} files to {args.out}" if args.out is not None else "")
    )
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from scanvib.cli.parsing import grid_flags, parse_grid, with_flags
    from scanvib.tuning.lock import lock_path, parts_dir
    from scanvib.tuning.sweep import run_sweep

    built = assembled_from_args(args)
    check_settings(built.config, built.explicit)  # the swept keys are checked by run_sweep
    config = built.config
    outputs = outputs_for(args, config, ("--samples", args.samples))
    out = outputs.file("--out", args.out, sidecar=True)
    outputs.file("the sweep's lock file", lock_path(out))
    outputs.folder("the sweep's parts folder", parts_dir(out))
    start = time.perf_counter()
    if bool(args.grid) == (args.samples is not None):
        raise ConfigError("give --grid (repeatable) or --samples FILE.csv, not both or neither")
    axes = parse_grid(args.grid)
    try:
        report = run_sweep(
            config,
            args.out,
            grid=axes or None,
            samples=args.samples,
            chunk_size=args.chunk_size,
            scheduler=args.scheduler,
            workers=args.workers,
            connect_timeout=args.connect_timeout,
            user_keys=built.explicit,
        )
    except ScanvibError as exc:
        raise with_flags(exc, grid_flags(args.grid, axes)) from None
    if report.already_complete:
        print(f"{args.out} is already complete ({report.n_runs} runs); nothing to do")
        return 0
    resumed = f", {report.resumed} chunks resumed" if report.resumed else ""
    print(
        f"wrote {report.n_runs} runs to {args.out} ({report.n_chunks} chunks{resumed}, "
        f"{report.diverged} diverged/failed) in {time.perf_counter() - start:.2f} s"
    )
    return 0


def cmd_tune(args: argparse.Namespace) -> int:
    from scanvib.cli.parsing import TUNE_FLAGS, parse_perturbation, parse_range, with_flags
    from scanvib.errors import ScanvibError
    from scanvib.io.files import check_file_target, provenance, write_json, write_text
    from scanvib.tuning.tune import STUDY_SETS, check_limits, search, tune_spec

    config = config_from_args(args, fixed=STUDY_SETS, fixed_why="tune searches it")
    outputs = outputs_for(args, config)
    outputs.file("--out", args.out)
    if args.report is not None:
        outputs.file("--report", args.report)
    start = time.perf_counter()
    limits = {"u_max": args.u_max, "speed_error": args.speed_error, "pole_rate": args.pole_rate}
    try:  # the order of the checks: limits, coarse, maxiter, ranges, plants, gains, effort
        check_limits(**limits, coarse=args.coarse, maxiter=args.maxiter)
        ranges = {
            f"controller.{key}": parse_range(text, key)
            for key in ("alpha", "beta", "T")
            if (text := getattr(args, f"{key}_range"))
        }
        perturb = [parse_perturbation(p, config) for p in args.perturb]
        spec = tune_spec(config, **limits, perturb=perturb, ranges=ranges, coarse=args.coarse,
                         maxiter=args.maxiter)  # fmt: skip
    except ScanvibError as exc:
        raise with_flags(exc, TUNE_FLAGS) from None
    check_file_target(args.out)
    if args.report:
        check_file_target(args.report)
    result = search(config, spec)
    if not result.best.feasible:
        raise ConfigError(
            f"no design meets the constraints (least violation {result.best.violation:.3g} at "
            f"alpha={result.best.design[0]:.4g}, beta={result.best.design[1]:.4g}, "
            f"T={result.best.design[2]:.4g}); loosen a limit or widen the ranges"
        )
    write_text(args.out, result.to_toml())
    if args.report:
        write_json(args.report, provenance(result.config, **result.to_dict()))
    print(f"{'design':<14}{'alpha':>9}{'beta':>9}{'T':>9}{'vib_rms':>11}{'u_max':>9}"
          f"{'|v_err|':>10}{'pole Re':>9}  feasible")  # fmt: skip
    for name, e in (("chosen", result.best), ("paper (60/160/0.1)", result.paper)):
        a, b, t = e.design
        print(
            f"{name[:14]:<14}{a:>9.4g}{b:>9.4g}{t:>9.4g}{e.vib_rms:>11.4g}{e.u_max:>9.4g}"
            f"{e.speed_error:>10.3g}{e.pole_real:>9.4g}  {e.feasible}"
        )
    print(
        f"wrote {args.out} ({result.evaluations} designs simulated, "
        f"{result.coarse_evaluations} in the coarse sweep) in {time.perf_counter() - start:.1f} s"
    )
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    """``simulate``, also with ``--log``, ``--input`` or ``--controller open-loop`` (issue 7)."""
    import numpy as np

    from scanvib.identify.logs import log_from_samples, read_input, write_log
    from scanvib.io.files import provenance, sidecar_path, write_csv, write_json
    from scanvib.model.loop import COLUMNS
    from scanvib.sim.metrics import compute_metrics
    from scanvib.sim.openloop import input_config, play
    from scanvib.sim.simulate import simulate

    open_loop = args.controller == "open-loop"
    if open_loop != (args.input is not None):
        raise ConfigError("--controller open-loop and --input FILE.csv go together")
    if open_loop:
        args.controller = None
    config = config_from_args(args)
    outputs = outputs_for(args, config, ("--input", args.input))
    for label, path in (("--out", args.out), ("--log", args.log)):
        if path is not None:
            outputs.file(label, path, sidecar=True)
    if args.log is not None and not open_loop and config.controller.sample_rate <= 0:
        raise ConfigError(
            "simulate --log needs a sampled controller; allowed: controller.sample_rate > 0 "
            "(e.g. --preset mems or --set controller.sample_rate=1000)"
        )
    if open_loop:
        t, u = read_input(args.input, warn=warn)
        config = input_config(config, t)
        result = play(config, t, u)
    else:
        result = simulate(config)
    metrics = compute_metrics(result)
    extra = {"input": args.input} if args.input is not None else {}
    if args.out is not None:
        if result.fault is None:
            write_csv(args.out, COLUMNS, result.data)
        else:  # a sampled run also flags the samples where the fault fallback acted
            data = np.column_stack([result.data, result.fault])
            write_csv(args.out, (*COLUMNS, "fault"), data)
        write_json(sidecar_path(args.out), provenance(config, metrics=metrics, data=args.out,
                                                      **extra))  # fmt: skip
    if args.log is not None:
        write_log(args.log, log_from_samples(result.samples, args.log))
        write_json(sidecar_path(args.log), provenance(config, metrics=metrics, log=args.log,
                                                      **extra))  # fmt: skip
    print(json_line(metrics))
    return 0

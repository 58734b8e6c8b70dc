"""Commands that run or analyse one configuration: config, simulate, paper, analyze, sweep, tune."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from scanvib.cli.common import (
    assembled_from_args,
    config_from_args,
    json_line,
    outputs_for,
    say,
    warn,
)
from scanvib.config.effect import check_settings
from scanvib.config.params import Config
from scanvib.config.sources import to_toml
from scanvib.errors import ConfigError, ParameterError, ScanvibError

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
    say(f"wrote {len(written)} files to {args.out} in {time.perf_counter() - start:.2f} s")
    return 0


#: ``analyze`` flags about Eq. (17) alone (G_s, Theorem 1, the α/β/T maps, its limit cycle).
PAPER_ANALYSIS_FLAGS = ("alpha_grid", "T_grid", "beta_grid", "beta_range", "q_beta", "q_z",
                        "limit_cycle")  # fmt: skip


def _analysis_outputs(args: argparse.Namespace, config: Config) -> str | None:
    """Claim ``analyze``'s outputs (``--out DIR`` with its ``analysis.json``, ``--json``)."""
    outputs = outputs_for(args, config)
    json_path = args.json
    if args.out is not None:
        default_json = str(Path(args.out) / "analysis.json")
        outputs.folder("--out", args.out, companions=[default_json])
        json_path = default_json if json_path is None else json_path
    if json_path is not None:
        outputs.file("--json", json_path)
    return json_path


def _analyze_rig(args: argparse.Namespace, config: Config) -> int:
    """``analyze`` of the rig controller: poles, sample-rate rule, margins (no Eq. 17 parts)."""
    from scanvib.analysis.rig_analysis import analyze_rig
    from scanvib.io.files import prepare_dir, provenance, write_json

    for name in PAPER_ANALYSIS_FLAGS:
        if getattr(args, name) is not None:
            flag = "--" + name.replace("_", "-")
            raise ParameterError(
                f"{flag} has no effect while controller.kind = 'rig' (it analyses Eq. 17); "
                f"allowed: leave {flag} unset, or controller.kind = 'paper'"
            )
    json_path = _analysis_outputs(args, config)
    result = analyze_rig(config)
    analysis = result.to_dict()
    if args.out is not None:
        prepare_dir(args.out)
        analysis["files"] = [str(p) for p in result.write(args.out)]
    if json_path is None:
        print(json.dumps(provenance(config, **analysis), indent=2, default=str))
        return 0
    write_json(json_path, provenance(config, **analysis))
    dom, m, r = analysis["dominant_pole"], analysis["margins"], analysis["sample_rate_rule"]
    print(f"stable: {analysis['stable']} (max Re p = {analysis['max_real_part']:.4g} 1/s; "
          f"sampled loop spectral radius {r['spectral_radius']:.6g})")  # fmt: skip
    print(f"dominant pole: {dom['re']:.4g}{dom['im']:+.4g}j rad/s, damping {dom['damping']:.3g}")
    print(f"margins at the motor input: gain {m['gain_margin_db']:.4g} dB, phase "
          f"{m['phase_margin_deg']:.4g} deg, delay {m['delay_margin_s']:.4g} s")  # fmt: skip
    return 0


def cmd_analyze(args: argparse.Namespace) -> int:
    from scanvib.analysis.maps import default_grids
    from scanvib.analysis.report import analyze
    from scanvib.analysis.theorem1 import DEFAULT_BETA_RANGE
    from scanvib.cli.parsing import parse_beta_range, parse_map_grid, parse_weight
    from scanvib.io.files import prepare_dir, provenance, write_json

    # Validate every input before touching the file system.
    config = config_from_args(args)
    if config.controller.kind == "rig":
        return _analyze_rig(args, config)
    defaults = default_grids()
    grids = {
        name: parse_map_grid(name, text) if (text := getattr(args, f"{name}_grid")) else grid
        for name, grid in defaults.items()
    }
    beta_range = parse_beta_range(args.beta_range) if args.beta_range else DEFAULT_BETA_RANGE
    q_beta = parse_weight(args.q_beta, 2, "Q_beta") if args.q_beta else None
    q_z = parse_weight(args.q_z, 4, "Q_z") if args.q_z else None
    json_path = _analysis_outputs(args, config)
    if args.out is not None:
        prepare_dir(args.out)
    result = analyze(
        config, beta_range=beta_range, Q_beta=q_beta, Q_z=q_z,
        limit_cycle=args.limit_cycle or "orbit",
    )  # fmt: skip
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
    if (lc := analysis["limit_cycle"]) is not None:
        cycle = (
            f"{lc['frequency_hz']:.4g} Hz, {1e3 * lc['amplitude_m_s']:.4g} mm/s in ẋ_t − v_td"
            if lc["sustained"]
            else "none"
        )
        rest = lc.get("from_rest")
        reached = "" if rest is None else f"; reached from rest: {rest['sustained']}"
        print(f"limit cycle ({lc['loop']} loop, {lc['method']}): {cycle}{reached}")
    say(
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
    outputs.folder("the sweep's parts folder", parts_dir(out), create=False)  # the sweep makes it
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
        say(f"{args.out} is already complete ({report.n_runs} runs); nothing to do")
        return 0
    resumed = f", {report.resumed} chunks resumed" if report.resumed else ""
    say(
        f"wrote {report.n_runs} runs to {args.out} ({report.n_chunks} chunks{resumed}, "
        f"{report.diverged} diverged/failed) in {time.perf_counter() - start:.2f} s"
    )
    return 0


def cmd_tune(args: argparse.Namespace) -> int:
    """``tune``: the family's values that minimise the suite objective (scanvib.tuning.tune)."""
    from scanvib.cli.parsing import (
        TUNE_FLAGS,
        parse_perturbation,
        parse_range,
        parse_range_item,
        with_flags,
    )
    from scanvib.errors import ParameterError
    from scanvib.io.files import check_file_target, provenance, write_json, write_text
    from scanvib.suite import SUITE_BASE
    from scanvib.tuning.tune import family_of, search, study_configs, tune_spec

    built = assembled_from_args(args, SUITE_BASE)
    family = family_of(built.config, args.family)
    kind = built.config.controller.kind
    if "controller.kind" in built.explicit and kind != family:
        raise ParameterError(
            f"controller.kind = {kind} has no effect here: tune --family {family} runs the "
            f"{family} controller; allowed: leave controller.kind unset or --family {kind}"
            if kind in ("paper", "rig")
            else f"controller.kind = {kind} cannot be tuned; allowed: paper or rig"
        )
    old = [f"--{k}-range" for k in ("alpha", "beta", "T") if getattr(args, f"{k}_range")]
    if old and family != "paper":
        raise ParameterError(
            f"{old[0]} is for --family paper; allowed with --family {family}: "
            "--range design.KEY=LO:HI"
        )
    check_settings(built.config, built.explicit,
                   runs=study_configs(built.config, family, args.scenario_dir))  # fmt: skip
    config = built.config
    outputs = outputs_for(args, config)
    outputs.file("--out", args.out)
    if args.report is not None:
        outputs.file("--report", args.report)
    start = time.perf_counter()
    try:
        ranges = {
            f"controller.{key}": parse_range(text, key)
            for key in ("alpha", "beta", "T")
            if (text := getattr(args, f"{key}_range"))
        }
        for item in args.ranges:
            key, span = parse_range_item(item)
            if key in ranges:
                raise ConfigError(f"--range {item!r} repeats the range of {key}")
            ranges[key] = span
        perturb = [parse_perturbation(p, config) for p in args.perturb]
        spec = tune_spec(
            config, family=family, scenarios=args.scenarios, folder=args.scenario_dir,
            seeds=args.seeds, u_max=args.u_max, speed_error=args.speed_error,
            pole_rate=args.pole_rate, perturb=perturb, ranges=ranges, starts=args.starts,
            maxiter=args.maxiter, confirm=args.confirm,
        )  # fmt: skip
    except ScanvibError as exc:
        raise with_flags(exc, TUNE_FLAGS) from None
    check_file_target(args.out)
    if args.report:
        check_file_target(args.report)
    result = search(config, spec)
    if not result.best.feasible:
        raise ConfigError(
            f"every candidate had a failed run (the start: {result.start.failed} of "
            f"{len(result.spec.scenarios) * result.spec.seeds} runs); narrow the ranges"
        )
    write_text(args.out, result.to_toml())
    if args.report:
        write_json(args.report, provenance(result.config, **result.to_dict()))
    names = list(result.best.per_scenario)
    print(f"{'candidate':<10}{'J [dB]':>9}{'mean dB':>9}{'penalty':>9}"
          + "".join(f"{n[:9]:>10}" for n in names))  # fmt: skip
    for label, e in (("chosen", result.best), ("start", result.start)):
        print(f"{label:<10}{e.objective:>9.2f}{e.mean_db:>9.2f}{e.penalty:>9.2f}"
              + "".join(f"{e.per_scenario[n]:>+10.2f}" for n in names))  # fmt: skip
    values = ", ".join(f"{k.key} = {v:.4g}" for k, v in zip(spec.knobs, result.best.values,
                                                              strict=True))  # fmt: skip
    print(f"chosen ({family}): {values}")
    confirmed = f", best {len(result.confirmed)} on {spec.seeds + spec.confirm} seeds"
    say(
        f"wrote {args.out} ({result.evaluations} candidates x {len(spec.scenarios)} scenarios "
        f"x {spec.seeds} seeds{confirmed if spec.confirm else ''}) in "
        f"{time.perf_counter() - start:.1f} s"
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

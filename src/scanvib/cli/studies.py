"""Study commands: experiment, robustness, compare, export-c."""

from __future__ import annotations

import argparse
import sys
import time

from scanvib.cli.common import assembled_from_args, config_from_args, outputs_for, say
from scanvib.config.effect import check_settings

__all__ = ["cmd_compare", "cmd_experiment", "cmd_export_c", "cmd_robustness"]


def cmd_experiment(args: argparse.Namespace) -> int:
    from scanvib.io.files import prepare_dir
    from scanvib.studies.experiment import (
        EXPERIMENT_DEFAULTS,
        PAIRS,
        STUDY_SETS,
        check_options,
        run_experiment,
        write_experiment,
    )

    config = config_from_args(
        args, EXPERIMENT_DEFAULTS, STUDY_SETS, "the experiment sets it for each of its runs"
    )
    check_options(config, args.seeds)
    outputs_for(args, config).folder("--out", args.out)
    prepare_dir(args.out)
    start = time.perf_counter()
    exp = run_experiment(config, args.seeds)
    written = write_experiment(exp, args.out)
    for label, ctrl, pas in PAIRS:
        m_c, m_p = exp.metrics[ctrl], exp.metrics[pas]
        print(f"{label}: vib_rms {m_c['vib_rms']:.4g} m/s² controlled, {m_p['vib_rms']:.4g} "
              f"passive, reduction {m_c['reduction_db']:+.2f} dB")  # fmt: skip
    say(f"wrote {len(written)} files to {args.out} in {time.perf_counter() - start:.2f} s")
    return 0


def cmd_robustness(args: argparse.Namespace) -> int:
    from scanvib.io.files import prepare_dir
    from scanvib.studies.robustness import (
        ROBUSTNESS_DEFAULTS,
        STUDY_SETS,
        check_options,
        run_robustness,
    )
    from scanvib.studies.robustness_report import summary, write_robustness

    config = config_from_args(
        args, ROBUSTNESS_DEFAULTS, STUDY_SETS, "the robustness study draws it for each run"
    )
    check_options(args.runs, args.spread, args.seed, args.workers, config)
    outputs_for(args, config).folder("--out", args.out)
    prepare_dir(args.out)
    start = time.perf_counter()
    study = run_robustness(config, args.runs, args.spread, args.seed, args.workers)
    written = write_robustness(study, args.out)
    info = summary(study)
    pct = info["percentiles"]
    if study.interrupted:
        print(f"scanvib: interrupted: {info['runs']} of {study.requested} runs finished, "
              "written", file=sys.stderr)  # fmt: skip
    print(f"stable: {info['stable']}/{info['runs']} ({100 * info['fraction_stable']:.1f}%)")
    for name in ("vib_rms", "speed_error_final"):
        if pct[name]["p50"] is not None:  # None: no run finished
            print(f"{name}: p5 {pct[name]['p5']:.4g}, median {pct[name]['p50']:.4g}, "
                  f"p95 {pct[name]['p95']:.4g}")  # fmt: skip
    say(f"wrote {len(written)} files to {args.out} in {time.perf_counter() - start:.2f} s")
    return 130 if study.interrupted else 0


def cmd_compare(args: argparse.Namespace) -> int:

    from scanvib.errors import ParameterError
    from scanvib.io.files import prepare_dir
    from scanvib.studies.compare import (
        COMPARE_DEFAULTS,
        run_compare,
        select,
        study_configs,
        study_sets,
    )
    from scanvib.studies.compare_report import recommended, write_compare

    folder = args.scenario_dir
    built = assembled_from_args(args, COMPARE_DEFAULTS)
    config = built.config
    check_settings(config, built.explicit, fixed=study_sets(config),
                   fixed_why="the comparison sets it for each method and scenario",
                   runs=study_configs(config, folder=folder))  # fmt: skip
    # Validate every scenario file, name and size before touching the file system.
    chosen, _ = select(config, args.scenarios, args.methods, folder)
    if args.list:
        for s in chosen:
            print(f"{s.name:<12} {s.config.simulation.duration:6.4g} s  {s.description}")
        return 0
    if args.out is None:
        raise ParameterError("--out is required; allowed: an output folder (or --list)")
    outputs_for(args, config).folder("--out", args.out)
    prepare_dir(args.out)
    start = time.perf_counter()
    cmp = run_compare(config, only=args.scenarios, methods=args.methods, folder=folder)
    written = write_compare(cmp, args.out)
    for s in cmp.scenarios:
        pick = recommended(cmp.outcomes[s.name])
        m = cmp.outcomes[s.name][pick].metrics if pick else {}
        print(f"{s.name}: recommended {pick or 'none'}"
              + (f" (vib_rms {m['vib_rms']:.4g} m/s², finished at {m['finish_time']:.4g} s)"
                 if pick else ""))  # fmt: skip
    say(f"wrote {len(written)} files to {args.out} in {time.perf_counter() - start:.2f} s")
    return 0


def cmd_export_c(args: argparse.Namespace) -> int:
    from scanvib.cli.parsing import parse_sample_rate
    from scanvib.export.c import MANIFEST, export_c
    from scanvib.gateway.reading import read_json

    config = config_from_args(args)
    outputs_for(args, config).folder("--out", args.out)
    rate = None if args.sample_rate is None else parse_sample_rate(args.sample_rate)
    written, vectors = export_c(
        config, args.out, sample_rate=rate, precision=args.precision,
        warn=lambda text: print(f"scanvib: warning: {text}", file=sys.stderr),
    )  # fmt: skip
    for note in vectors.notes:
        print(f"note: {note}")
    n = vectors.summary
    say(f"wrote {len(written)} files to {args.out} ({args.precision}, "
          f"{vectors.config.controller.sample_rate:g} Hz): {n['samples']} vectors, "
          f"{n['saturated']} saturated, {n['fault_flagged']} fault-flagged")  # fmt: skip
    manifest = next(path for path in written if path.name == MANIFEST)
    check = read_json(manifest, what=f"export manifest {str(manifest)!r}")["self_check"]
    how = check["method"] + (f", {check['emulated_because']}" if check["emulated_because"] else "")
    print(f"self-check: PASS, max error {check['max_error']:.3g} ({how}); again: cd {args.out} "
          "&& cc -std=c99 -O2 -o test_vectors test_vectors.c scanvib_ctrl.c -lm && "
          "./test_vectors vectors.csv")  # fmt: skip
    return 0

"""Markdown of the sampled-loop benchmarks (:mod:`sampled`), for ``bench/run.py``."""

from __future__ import annotations

from typing import Any

__all__ = ["sampled_markdown"]


def sampled_markdown(res: dict[str, Any]) -> list[str]:
    """Markdown lines of the sampled-loop sections present in ``res``."""
    lines: list[str] = []
    for name in ("sampled_check", "sampled_cost", "sweep", "scaling", "memory_sampled",
                 "startup_sweep"):  # fmt: skip
        if "error" in res.get(name, {}):
            lines += [f"## {name}: failed ({res[name]['error']})", ""]
    res = {k: v for k, v in res.items() if not (isinstance(v, dict) and "error" in v)}
    if "sampled_check" in res:
        k = res["sampled_check"]
        lines += [
            "## 5. Sampled loop in C (bench/loop_sampled.c) against scanvib",
            f"- ideal sensors, flat plate: max |Δx̃_s|/peak {k['ideal_rel_pos_max_rel_error']:.2g},"
            f" final x̃_s rel. error {k['ideal_final_rel_pos_rel_error']:.2g}"
            f" (identical bits: {k['ideal_identical_bits']}); random plate: final x̃_s rel. error"
            f" {k['ideal_random_plate_final_rel_pos_rel_error']:.2g}"
            f" → {'OK' if k['ideal_ok'] else 'FAIL'}",
            f"- MEMS sensors, {k['sensors_seeds']} seeds: mean vib_rms scanvib"
            f" {k['sensors_vib_rms_scanvib_mean']:.5g}, C {k['sensors_vib_rms_c_mean']:.5g} m/s²"
            f" ({k['sensors_vib_rms_rel_diff']:+.2%}, z {k['sensors_vib_rms_diff_z']:+.1f}; worst"
            f" seed {k['sensors_vib_rms_max_rel_diff_per_seed']:.2%}; identical bits:"
            f" {k['sensors_identical_bits']}) →"
            f" {'OK' if k['sensors_ok'] else 'FAIL'}",
            "",
        ]
    if "sampled_cost" in res:
        k = res["sampled_cost"]
        lines += [
            f"## 6. Per-run cost of a sampled mems run (3 s, 1 kHz, dt 0.1 ms), one thread,"
            f" {k['runs']} runs",
            f"- scanvib simulate_many(parallel=False): {k['seconds_per_run_scanvib'] * 1e3:.2f} ms;"
            f" C: {k['seconds_per_run_c'] * 1e3:.2f} ms → **{k['ratio']:.2f}× C**"
            f" (target ≤ {k['target']})",
            f"- marginal cost (2n runs − n runs): {k['seconds_per_run_scanvib_marginal'] * 1e3:.2f}"
            f" ms → {k['ratio_marginal']:.2f}× C",
            "",
        ]
    if "sweep" in res:
        k = res["sweep"]
        lines += [
            f"## 7. {k['runs']}-run sweep, mems, {k['settings']}, 3 s,"
            f" {k['cores']} cores (`scanvib sweep`)",
            f"- wall {k['wall_seconds']:.1f} s, peak RSS {k['peak_rss_mb']:.0f} MB",
        ]
        if "ratio" in k:
            lines.append(
                f"- C continuous loop, {k['runs']} runs, 1 core:"
                f" {k['c_continuous_wall_seconds']:.1f} s → **{k['ratio']:.2f}×**"
                f" (target ≤ {k['target']})"
            )
        lines.append("")
    if "scaling" in res:
        k = res["scaling"]
        lines += [
            f"## 8. Scaling, {k['runs']} sampled runs",
            f"- simulate_many threads=1: {k['threads_1_seconds']:.2f} s, threads=2:"
            f" {k['threads_2_seconds']:.2f} s → speedup {k['speedup_2_threads']:.2f}×",
        ]
        if "sweep_dask_seconds" in k:
            lines.append(
                f"- sweep, prange: {k['sweep_prange_seconds']:.2f} s; local Dask,"
                f" {k['dask_workers']} workers: {k['sweep_dask_seconds']:.2f} s"
                f" → {k['dask_to_prange']:.2f}× prange"
            )
        lines.append("")
    if "memory_sampled" in res:
        k = res["memory_sampled"]
        base = k["base_1000x3s"]
        lines += [
            "## 9. Peak RSS and wall time of sampled jobs against the 1,000 × 3 s sweep",
            "Sweeps: mems, random plate, |u| ≤ 0.3, Parquet, chunks of 1,000 runs."
            " RSS: the largest process.",
            f"- 1,000 × 3 s: {base['wall_seconds']:.1f} s, {base['peak_rss_mb']:.0f} MB",
        ]
        for name, case in k.items():
            if isinstance(case, dict) and name != "base_1000x3s":
                what = "`scanvib robustness`" if case["study"] else "sweep"
                lines.append(
                    f"- {what} {case['runs']} × {case['duration_s']:g} s: wall"
                    f" {case['wall_seconds']:.1f} s ({case['wall_ratio']:.2f}×), RSS"
                    f" {case['peak_rss_mb']:.0f} MB ({case['rss_ratio']:.2f}×)"
                )
        lines.append("")
    if "startup_sweep" in res:
        k = res["startup_sweep"]
        lines += [
            "## 10. Fixed cost of a sweep, warm cache",
            f"- 1-run sweep {k['one_run_sweep_seconds']:.2f} s − per run"
            f" {k['per_run_seconds'] * 1e3:.1f} ms → **{k['fixed_seconds']:.2f} s**"
            f" (target < {k['target']} s); `import scanvib.cli` {k['import_cli_seconds']:.2f} s",
            "",
        ]
    return lines

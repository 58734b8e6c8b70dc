"""Issue 14's targets for the rig controller, measured on the long-scan suite.

Every figure is a median over seeds (sensor noise and, on the rough plate, the
plate profile): ``--seeds`` (default 10) per scenario and method, 30 s scans at
1 kHz with the MEMS sensors and |u| ≤ 0.3 (the suite's base rig), each method
designed by its own rule on the scenario's nominal model, exactly as
``scanvib compare`` builds its cells. Measured:

1. per scenario, vib_rms of every method and the rig controller's level against
   passive (dB) and against the best other method;
2. limit cycles (any seed), speed ripple (median RMS of ẋ_t − v_td over the scan
   window, in % of V_d), the largest |u| against the limit, and the finish time
   (median; the metric ``finish_time``) against the paper design's;
3. robustness: ``--draws`` (default 1000) draws of ±30 % plant mismatch with new
   sensor seeds on the rough-plate scan, the controller designed on the nominal
   plant (:func:`scanvib.studies.robustness.run_robustness`);
4. five seeded plants across k_s/m_s 500–10000, c_s/m_s 0.5–20 (log-uniform),
   d 0–2 (uniform), b_t/m_t and c_t/m_t 0.2–2 (log-uniform), each designed by
   ``scanvib design``'s rule from its own configuration (|u| ≤ 6·(c_t/b_t)·V_d, the
   paper rig's headroom), ``--plant-seeds`` seeds (default 3), the rig controller
   against passive and the others;
5. ideal sensors on the Section 4 step (3 s): the rig controller sampled at
   10 kHz against Eq. (17) in continuous time.

Usage: ``python bench/targets.py [--seeds K] [--draws N] [--plant-seeds K] [--out DIR]``;
writes ``DIR/targets.json``, ``DIR/targets.md``, ``DIR/methods.md`` (every method
against passive) and ``DIR/which_controller.md`` (the README's "Which controller for
my rig?", written from the numbers; default ``bench/results``). ``--from-json FILE``
rewrites the markdown files of a saved run.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from scanvib.config.params import PRESETS
from scanvib.io.files import provenance, write_json, write_text
from scanvib.sim.batch import simulate_many
from scanvib.sim.metrics import compute_metrics
from scanvib.sim.simulate import simulate
from scanvib.studies.compare import METHODS, build_cell
from scanvib.studies.robustness import run_robustness
from scanvib.suite import Scenario, load_suite, seeded, suite_base
from scanvib.tuning.design import design_config

OTHERS = [m for m in METHODS if m != "rig"]


def suite_table(scenarios: list[Scenario], seeds: int, methods: list[str]) -> dict[str, Any]:
    """Median metrics per scenario and method over ``seeds`` (one batch per scenario)."""
    table: dict[str, Any] = {}
    for sc in scenarios:
        cells = [
            build_cell(dataclasses.replace(sc, config=seeded(sc.config, s),
                                           nominal=seeded(sc.nominal, s)), m)
            for s in range(seeds) for m in methods
        ]  # fmt: skip
        batch = simulate_many([c.config for c in cells], False, designs=[c.design for c in cells],
                              shapers=[c.shaper for c in cells])  # fmt: skip
        rows: dict[str, list[dict[str, Any]]] = {m: [] for m in methods}
        for i, cell in enumerate(cells):
            m = batch.run_metrics(i) if not batch.failed[i] else None
            rows[cell.method].append(m)
        entry = {}
        for m, runs in rows.items():
            ok = [r for r in runs if r is not None]
            done = [r["finish_time"] for r in ok if r["finish_time"] is not None]
            entry[m] = {
                "failed": len(runs) - len(ok),
                # median over the seeds that finished; None if one did not
                "finish_time": float(np.median(done)) if len(done) == len(runs) else None,
                "vib_rms": float(np.median([r["vib_rms"] for r in ok])) if ok else math.nan,
                "limit_cycles": int(sum(bool(r["limit_cycle"]) for r in ok)),
                "speed_error_rms": float(np.median([r["speed_error_rms"] for r in ok])),
                "u_max": float(max(r["u_max"] for r in ok)),
            }
        entry["_speed"] = sc.config.reference.speed
        entry["_u_limit"] = sc.config.actuator.u_max
        table[sc.name] = entry
    return table


def db(a: float, b: float) -> float:
    return 20 * math.log10(a / b)


def verdicts(table: dict[str, Any]) -> dict[str, Any]:
    """The rig controller against passive and the others, per scenario."""
    out = {}
    for name, e in table.items():
        rig = e["rig"]["vib_rms"]
        others = {m: e[m]["vib_rms"] for m in e if not m.startswith("_") and m != "rig"}
        best = min(others, key=lambda m: others[m])
        paper_finish = e.get("paper", {}).get("finish_time")
        rig_finish = e["rig"].get("finish_time")
        out[name] = {
            "rig_vs_passive_db": db(rig, others["passive"]),
            "best_other": best,
            "rig_vs_best_db": db(rig, others[best]),
            "wins": rig < others[best],
            "limit_cycles": e["rig"]["limit_cycles"],
            "ripple_pct": 100 * e["rig"]["speed_error_rms"] / e["_speed"],
            "u_max": e["rig"]["u_max"],
            "u_limit": e["_u_limit"],
            "finish": rig_finish,
            "paper_finish": paper_finish,
            "finish_ratio": (rig_finish / paper_finish if rig_finish and paper_finish else None),
        }
    return out


def random_plants(count: int, seed: int = 14) -> list[dict[str, float]]:
    """``count`` plants across the issue's ranges (module docstring), seeded."""
    rng = np.random.default_rng(seed)

    def logu(lo: float, hi: float) -> float:
        return float(np.exp(rng.uniform(math.log(lo), math.log(hi))))

    return [
        {"ks_ms": logu(500, 10000), "cs_ms": logu(0.5, 20), "d": float(rng.uniform(0, 2)),
         "bt_mt": logu(0.2, 2), "ct_mt": logu(0.2, 2)}
        for _ in range(count)
    ]  # fmt: skip


def plant_study(plants: list[dict[str, float]], seeds: int) -> list[dict[str, Any]]:
    out = []
    for plant in plants:
        base = suite_base().with_values("plant", **plant)
        need = plant["ct_mt"] / plant["bt_mt"] * base.reference.speed
        base = base.with_values("actuator", u_max=6 * need)
        try:
            design_config(base)
        except Exception as exc:  # a refusal is a result here
            out.append({"plant": plant, "refused": str(exc)})
            continue
        table = suite_table(load_suite(base), seeds, list(METHODS))
        out.append({"plant": plant, "verdicts": verdicts(table), "table": table})
    return out


def continuous_check() -> dict[str, float]:
    paper = PRESETS["paper"]  # Section 4: ideal sensors, 3 s, continuous Eq. (17)
    eq17 = compute_metrics(simulate(paper))["vib_rms"]
    rig = design_config(paper.with_values("controller", sample_rate=10000.0))
    ours = compute_metrics(simulate(rig))["vib_rms"]
    return {"eq17_continuous": eq17, "rig_10khz": ours, "rig_vs_eq17_db": db(ours, eq17)}


def robust_check(draws: int) -> dict[str, Any]:
    rough = next(s for s in load_suite() if s.name == "rough")
    designed = design_config(rough.nominal)
    study = run_robustness(designed, runs=draws, spread=0.3, seed=14, progress=False)
    vib = study.column("vib_rms")
    nominal = float(study.nominal["vib_rms"] or math.nan)
    lc = study.column("limit_cycle")
    return {
        "draws": draws,
        "stable_pct": 100 * study.fraction_stable,
        "no_limit_cycle_pct": 100 * float(np.mean(lc == 0)),
        "nominal_vib": nominal,
        "p95_vib": float(np.percentile(vib, 95)),
        "p95_vs_nominal_db": db(float(np.percentile(vib, 95)), nominal),
    }


def methods_table(res: dict[str, Any]) -> str:
    """Every method's median vib_rms against passive, dB, per scenario, and the mean."""
    suite = res["suite"]
    names = list(suite)
    methods = [m for m in next(iter(suite.values())) if not m.startswith("_")]
    lines = ["| method | " + " | ".join(names) + " | mean |",
             "|---|" + "---|" * (len(names) + 1)]  # fmt: skip
    for m in methods:
        row = [db(suite[n][m]["vib_rms"], suite[n]["passive"]["vib_rms"]) for n in names]
        lines.append(f"| `{m}` | " + " | ".join(f"{x:+.1f}" for x in row)
                     + f" | {sum(row) / len(row):+.1f} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def seconds(value: float | None) -> str:
    return "—" if value is None else f"{value:.2f} s"


def markdown(res: dict[str, Any]) -> str:
    lines = [
        "| scenario | rig vib_rms | vs passive | best other | vs best | limit cycles | "
        "ripple | max \\|u\\| | finish (paper) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, v in res["verdicts"].items():
        rig = res["suite"][name]["rig"]["vib_rms"]
        fin = f"{seconds(v['finish'])} ({seconds(v['paper_finish'])})"
        cells = [
            name, f"{rig:.3g}", f"{v['rig_vs_passive_db']:+.1f} dB", v["best_other"],
            f"{v['rig_vs_best_db']:+.1f} dB", str(v["limit_cycles"]), f"{v['ripple_pct']:.2f} %",
            f"{v['u_max']:.3g} / {v['u_limit']:g}", fin,
        ]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    r = res["robust"]
    lines += ["", f"Robustness ({r['draws']} draws, ±30 %, rough plate): {r['stable_pct']:.1f} % "
              f"stable, {r['no_limit_cycle_pct']:.1f} % without a limit cycle, p95 vib_rms "
              f"{r['p95_vib']:.4g} against nominal {r['nominal_vib']:.4g} "
              f"({r['p95_vs_nominal_db']:+.1f} dB)."]  # fmt: skip
    c = res["continuous"]
    lines += [
        "",
        f"Section 4 step, ideal sensors, 3 s: rig at 10 kHz {c['rig_10khz']:.4g} m/s² "
        f"against continuous Eq. (17) {c['eq17_continuous']:.4g} ({c['rig_vs_eq17_db']:+.1f} dB).",
    ]
    lines += [
        "",
        "| plant (k_s/m_s, c_s/m_s, d, b_t/m_t, c_t/m_t) | rig vs passive per scenario [dB] "
        "| wins |",
        "|---|---|---|",
    ]
    for p in res["plants"]:
        pl = p["plant"]
        label = (
            f"{pl['ks_ms']:.0f}, {pl['cs_ms']:.2f}, {pl['d']:.2f}, {pl['bt_mt']:.2f}, "
            f"{pl['ct_mt']:.2f}"
        )
        if "refused" in p:
            lines.append(f"| {label} | refused: {p['refused']} | |")
            continue
        vs = ", ".join(f"{n} {v['rig_vs_passive_db']:+.1f}" for n, v in p["verdicts"].items())
        wins = sum(v["wins"] for v in p["verdicts"].values())
        lines.append(f"| {label} | {vs} | {wins} of {len(p['verdicts'])} |")
    return "\n".join(lines) + "\n"


LABELS = {
    "flat": "the flat plate", "rough": "the rough plate", "seams": "the weld seams",
    "mode_-20": "the mode 20 % below the model", "mode_+20": "the mode 20 % above the model",
    "coulomb": "Coulomb friction", "raster": "the raster job",
}  # fmt: skip


def which_controller(res: dict[str, Any], seeds: int) -> str:
    """The README section "Which controller for my rig?", written from the measured numbers."""
    v, suite = res["verdicts"], res["suite"]
    won = [n for n in v if v[n]["wins"]]
    lost = [n for n in v if not v[n]["wins"]]
    quiet = [n for n in v if v[n]["rig_vs_passive_db"] <= -6.0]
    louder = [n for n in v if v[n]["rig_vs_passive_db"] > 1.0]

    def label(n: str) -> str:
        return LABELS.get(n, n)

    def in_time(n: str) -> tuple[str, float]:
        """The best method other than the rig and the half-speed scan, and the rig's dB to it."""
        e = suite[n]
        vib = {m: e[m]["vib_rms"] for m in e if not m.startswith("_")
               and m not in ("rig", "passive_slow")}  # fmt: skip
        best = min(vib, key=lambda m: vib[m])
        return best, db(e["rig"]["vib_rms"], vib[best])

    timely = [n for n in v if in_time(n)[1] < 0]
    losses = "; ".join(
        f"{label(n)}: `{v[n]['best_other']}` is {v[n]['rig_vs_best_db']:.1f} dB quieter"
        for n in lost
    )
    lines = [
        f"Measured by `bench/targets.py` ({seeds} sensor and plate seeds per cell, median; "
        "30 s scans at 1 kHz with the MEMS sensors, |u| ≤ 0.3; every method designed on the "
        "scenario's nominal model), for the rig controller that `scanvib design` writes:",
        "",
        "- **Against doing nothing.** Against the passive input: "
        + ", ".join(f"{label(n)} {v[n]['rig_vs_passive_db']:+.1f} dB" for n in v) + ".",
        "- **Where it wins.** "
        + ("Quieter than every other method on " + ", ".join(
            f"{label(n)} ({v[n]['rig_vs_best_db']:+.1f} dB against `{v[n]['best_other']}`)"
            for n in won) + "." if won else "Against every other method: in no scenario.")
        + " Among the methods that scan at full speed (all but `passive_slow`, which takes "
        "twice as long): "
        + (", ".join(f"{label(n)} ({in_time(n)[1]:+.1f} dB against `{in_time(n)[0]}`)"
                     for n in timely) if timely else "nowhere") + ".",
        f"- **Where it loses, and by how much.** {losses[:1].upper()}{losses[1:]}.",
    ]  # fmt: skip
    if louder:
        lines.append("- **Louder than passive** by more than 1 dB: "
                     + ", ".join(f"{label(n)} ({v[n]['rig_vs_passive_db']:+.1f} dB)"
                                 for n in louder) + ".")  # fmt: skip
    lines.append("- **At least 6 dB quieter than passive:** "
                 + (", ".join(label(n) for n in quiet) or "nowhere") + ".")  # fmt: skip
    r, c = res["robust"], res["continuous"]
    lines += [
        f"- **Mismatch.** {r['draws']} draws of ±30 % plant mismatch on the rough plate: "
        f"{r['stable_pct']:.1f} % stable, {r['no_limit_cycle_pct']:.1f} % without a limit cycle, "
        f"p95 vibration {r['p95_vs_nominal_db']:+.1f} dB against the nominal plant.",
        f"- **Ideal sensors** (the Section 4 step, 3 s): {c['rig_vs_eq17_db']:+.1f} dB against "
        "Eq. (17) in continuous time (the rule's quiet-sensor weights, sampled at 10 kHz).",
        "",
        "What to check on your own rig:",
        "",
        "- **Limit cycle.** Run `scanvib compare --config design.toml` (column `limit_cycle`) "
        "and `scanvib analyze`: under the dead zone a cycle can coexist with a quiet scan and "
        "start at the first weld seam.",
        "- **Sensor noise.** The rule scales the accelerometer path by the noise density you "
        "give in `[sensors]`; if your accelerometers are noisier than the datasheet, the drive "
        "shakes the probe with their noise. Measure the density at standstill.",
        "- **Sample rate.** `scanvib design` refuses a rate below the one-rule minimum "
        "(ω_max·h ≤ 0.6 and a stable sampled loop) and names the lowest rate that works.",
    ]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--draws", type=int, default=1000)
    ap.add_argument("--plant-seeds", type=int, default=3)
    ap.add_argument("--plants", type=int, default=5)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results"))
    ap.add_argument("--from-json", metavar="FILE", help="rewrite the markdown of a saved run")
    args = ap.parse_args()
    if args.from_json:
        saved = json.loads(Path(args.from_json).read_text())
        res, seeds = saved["targets"], saved["seeds"]
        out = Path(args.out)
        write_text(out / "targets.md", markdown(res))
        write_text(out / "which_controller.md", which_controller(res, seeds))
        write_text(out / "methods.md", methods_table(res))
        print(which_controller(res, seeds))
        return
    start = time.perf_counter()
    suite = suite_table(load_suite(), args.seeds, list(METHODS))
    res: dict[str, Any] = {"suite": suite, "verdicts": verdicts(suite)}
    res["continuous"] = continuous_check()
    res["robust"] = robust_check(args.draws)
    res["plants"] = plant_study(random_plants(args.plants), args.plant_seeds)
    res["seconds"] = time.perf_counter() - start
    res["machine"] = f"{platform.machine()}, {platform.processor() or 'unknown cpu'}"
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "targets.json", provenance(suite_base(), targets=res, seeds=args.seeds))
    text = markdown(res)
    write_text(out / "targets.md", text)
    write_text(out / "which_controller.md", which_controller(res, args.seeds))
    write_text(out / "methods.md", methods_table(res))
    print(text)
    print(f"{res['seconds']:.0f} s")


if __name__ == "__main__":
    main()

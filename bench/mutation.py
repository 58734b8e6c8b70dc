"""Issue 15 point 7: mutation testing of the core modules with mutmut 3 (``make mutation``).

Two steps, around ``mutmut run``:

``prepare --work DIR``
    Copies the working tree's ``src/``, ``tests/`` and ``pyproject.toml`` into
    ``DIR`` (outside the checkout, so that no mutated file is ever written under
    ``src/``) and removes the ``@njit(...)`` decorator lines of the core modules
    (:data:`CORE`) in that copy. mutmut 3 leaves every decorated function
    unmutated (its trampolines cannot wrap a decorator's result), and the run
    sets ``NUMBA_DISABLE_JIT=1``, under which ``njit`` returns the function
    unchanged: the copy computes exactly what the decorated source computes as
    plain Python, and its kernels can be mutated.
``report --work DIR --out OUT``
    Reads mutmut's result files (``DIR/mutants/**/*.py.meta``) and writes
    ``OUT/mutation.json`` and ``OUT/mutation.md``: per module and overall, the
    killed, survived, timed-out, untested and total mutants and the kill rate,
    raw (killed / total) and net of the equivalent mutants listed in
    :data:`EQUIVALENT` (killed / (total - equivalent)). Prints the table.

Usage: ``python bench/mutation.py prepare --work /tmp/scanvib-mutation`` then, in
``DIR``, ``NUMBA_DISABLE_JIT=1 nice -n 15 mutmut run --max-children 1``, then
``python bench/mutation.py report --work DIR --out bench/results``.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import re
import shutil
import sys
from importlib.metadata import version
from pathlib import Path

__all__ = ["CORE", "EQUIVALENT", "prepare", "report", "strip_njit", "summarise"]

ROOT = Path(__file__).resolve().parents[1]

#: The core modules (paths relative to the checkout), in the order of the report.
CORE = (
    "src/scanvib/model/reference.py",
    "src/scanvib/model/plant.py",
    "src/scanvib/sim/runge_kutta.py",
    "src/scanvib/model/controller.py",
    "src/scanvib/model/loop.py",
    "src/scanvib/discrete/controller.py",
    "src/scanvib/discrete/sampled.py",
    "src/scanvib/sim/metrics.py",
)

_P = "scanvib.model.plant.x_"
_M = "scanvib.sim.metrics.x_"
_DC = "scanvib.discrete.controller.x_"
_DS = "scanvib.discrete.sampled.x_"
_C = "scanvib.discrete.controller.xǁControllerǁ"
_NAN_NONE = "None stored in a float64 array is NaN, the value the code stores (plain Python)"
_SORTED = "sorts samples that are already in time order: lexsort is then the identity"

#: Mutants with no observable effect: mutmut name -> one-line reason.
EQUIVALENT: dict[str, str] = {
    _P + "deadzone__mutmut_1": "g > d to g >= d: at g = d both branches give 0.0",
    _P + "deadzone__mutmut_3": "g < -d to g <= -d: at g = -d both branches give 0.0",
    _P + "friction_law__mutmut_16": "sign at head_vel = 0: unreachable, |0| < v_stick "
    "for every v_stick > 0 the configuration allows",
    _P + "friction_law__mutmut_22": "f_kinetic / sign for * sign: sign is ±1, exact either way",
    _M + "metrics_start__mutmut_3": _NAN_NONE,
    _M + "metrics_add__mutmut_54": _NAN_NONE,
    _M + "settle_step__mutmut_6": "pending flag None (NaN) instead of 1.0: only compared with 0",
    _M + "settle_step__mutmut_7": "pending flag 2.0 instead of 1.0: only compared with 0",
    _M + "detrended_peak_to_peak__mutmut_11": _SORTED,
    _M + "detrended_peak_to_peak__mutmut_12": _SORTED,
    _M + "detrended_peak_to_peak__mutmut_15": _SORTED,
    _M + "detrended_peak_to_peak__mutmut_16": _SORTED,
    **{
        _M + f"{fn}__mutmut_{k}": "dtype=float dropped: integer samples give the same "
        "result (checked on random integer inputs; promotion at the first float operation)"
        for fn, ks in (("settling_time", (3, 5, 17, 19)), ("detrended_peak_to_peak", (3, 5, 8, 10)))
        for k in ks
    },
    _M + "detrended_peak_to_peak__mutmut_13": "two samples left unsorted: they lie on "
    "their own line, ptp 0 in either order (checked on 2000 random pairs)",
    _M + "compute_metrics__mutmut_4": "dtype of result.data, which is float64 already",
    _M + "compute_metrics__mutmut_6": "dtype of result.data, which is float64 already",
    _DC + "is_fault__mutmut_14": "range(4) adds the command, whose finiteness the line "
    "before checks",
    _DC + "controller_step__mutmut_29": "None stored in the bool field is False (plain Python)",
    _DC + "controller_step__mutmut_37": "healthy samples: the last good readings were just "
    "set to m in the same step",
    _DS + "output_row__mutmut_11": "kind != 'passive' after the passive early return: always true",
    _C + "__init____mutmut_9": "u set before reset(), which sets it to the design's initial_u",
    _C + "__init____mutmut_10": "u set before reset(), which sets it to the design's initial_u",
    _C + "_resolve__mutmut_2": "the entry point depends on the arguments' types only; 1.0 "
    "is a float like 0.0",
    **{
        _C + f"run__mutmut_{k}": "whether trace keeps the state history does not change u"
        for k in (2, 4, 5)
    },
    _DS + "output_row__mutmut_12": "kind != 'passive' after the passive early return: always true",
}

#: Code that runs only with numba: the lookup of the compiled entry point
#: (``dispatcher.compile``), which plain Python skips, so its mutants cannot be judged
#: here ("needs numba"; they count as not killed in the raw and net rates).
NEEDS_NUMBA = (_DC + "_compiled_entry", _C + "_resolve__mutmut_6")

#: A numba decorator line of the core modules (optionally with a trailing comment).
_NJIT_LINE = re.compile(r"^[ \t]*@njit(\([^()]*\))?[ \t]*(#.*)?\n", re.MULTILINE)


def strip_njit(source: str) -> str:
    """The module source without its ``@njit(...)`` decorator lines.

    Examples
    --------
    >>> strip_njit("@njit(cache=True)  # hot\\ndef f(x):\\n    return x\\n")
    'def f(x):\\n    return x\\n'
    """
    return _NJIT_LINE.sub("", source)


def prepare(work: Path) -> None:
    """Fill ``work`` with a copy of the working tree whose core kernels are undecorated."""
    if work.resolve().is_relative_to(ROOT):
        raise SystemExit(f"mutation work folder {work} is inside the checkout {ROOT}; use /tmp")
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.nbi", "*.nbc", ".hypothesis")
    for name in ("src", "tests"):
        shutil.copytree(ROOT / name, work / name, ignore=ignore)
    shutil.copy2(ROOT / "pyproject.toml", work / "pyproject.toml")
    for rel in CORE:
        path = work / rel
        path.write_text(strip_njit(path.read_text(encoding="utf-8")), encoding="utf-8")
    print(f"prepared {work} ({len(CORE)} core modules undecorated)")


def _status(code: int | None) -> str:
    """mutmut's name for a mutant's exit code (killed, survived, timeout, ...)."""
    from mutmut.stats import status_by_exit_code

    return status_by_exit_code[code]


def summarise(work: Path) -> dict:
    """Counts per core module and overall from mutmut's ``.meta`` files under ``work``."""
    modules = []
    survivors: dict[str, list[str]] = {}
    for rel in CORE:
        meta = work / "mutants" / (rel + ".meta")
        if not meta.exists():
            continue
        codes = json.loads(meta.read_text(encoding="utf-8"))["exit_code_by_key"]
        counts = {"killed": 0, "survived": 0, "timeout": 0, "no tests": 0, "other": 0}
        equivalent = needs_numba = 0
        for name, code in codes.items():
            status = _status(code)
            counts[status if status in counts else "other"] += 1
            if status == "killed" or status == "timeout":
                continue
            if name in EQUIVALENT:
                equivalent += 1
            elif name.startswith(NEEDS_NUMBA):
                needs_numba += 1
            else:
                survivors.setdefault(rel, []).append(name)
        modules.append(
            {"module": rel, **counts, "equivalent": equivalent, "needs numba": needs_numba,
             "total": len(codes)}
        )  # fmt: skip
    keys = ("killed", "survived", "timeout", "no tests", "other", "equivalent", "needs numba")
    overall = {key: sum(m[key] for m in modules) for key in (*keys, "total")}
    for row in [*modules, overall]:
        total, killed = row["total"], row["killed"] + row["timeout"]
        row["raw_rate"] = killed / total if total else None
        net = total - row["equivalent"]
        row["net_rate"] = killed / net if net else None
        reachable = net - row["needs numba"]
        row["reachable_rate"] = killed / reachable if reachable else None
    return {
        "date": dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "tool": f"mutmut {version('mutmut')}",
        "modules": modules,
        "overall": overall,
        "equivalent": {k: v for k, v in EQUIVALENT.items()},
        "survivors": survivors,
    }


def _pct(rate: float | None) -> str:
    return "-" if rate is None else f"{100 * rate:.1f} %"


def markdown(summary: dict) -> str:
    """The report as a Markdown table (timeouts count as killed)."""
    lines = [
        "# Mutation testing of the core (issue 15 point 7)",
        "",
        f"{summary['tool']}, {summary['date']}, `make mutation` (NUMBA_DISABLE_JIT=1, "
        "plain-Python kernels). Raw rate = (killed + timeout) / total; net rate = the "
        "same over total − equivalent (listed below); reachable also leaves out the "
        "mutants of code that needs numba (the compiled entry-point lookup), which count as "
        "not killed in the other two.",
        "",
        "| module | killed | survived | timeout | no tests | equivalent | needs numba | total "
        "| raw rate | net rate | reachable |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for row in [*summary["modules"], {"module": "**overall**", **summary["overall"]}]:
        lines.append(
            f"| {row['module']} | {row['killed']} | {row['survived']} | {row['timeout']} "
            f"| {row['no tests']} | {row['equivalent']} | {row['needs numba']} | {row['total']} "
            f"| {_pct(row['raw_rate'])} | {_pct(row['net_rate'])} "
            f"| {_pct(row['reachable_rate'])} |"
        )
    if summary["equivalent"]:
        lines += ["", "## Equivalent mutants", ""]
        lines += [f"- `{k}`: {v}" for k, v in summary["equivalent"].items()]
    if summary["survivors"]:
        lines += ["", "## Survivors and untested (`mutmut show NAME` in the work folder)", ""]
        for module, names in summary["survivors"].items():
            lines += [f"- {module}: " + ", ".join(f"`{n}`" for n in names)]
    return "\n".join(lines) + "\n"


def report(work: Path, out: Path) -> dict:
    """Write ``out/mutation.json`` and ``out/mutation.md``; print the table."""
    summary = summarise(work)
    out.mkdir(parents=True, exist_ok=True)
    (out / "mutation.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    text = markdown(summary)
    (out / "mutation.md").write_text(text, encoding="utf-8")
    print(text)
    return summary


def main(argv: list[str] | None = None) -> int:
    """Command line: ``prepare`` or ``report``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("step", choices=("prepare", "report"))
    parser.add_argument("--work", type=Path, default=Path("/tmp/scanvib-mutation"))
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results")
    args = parser.parse_args(argv)
    if args.step == "prepare":
        prepare(args.work)
    else:
        report(args.work, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())

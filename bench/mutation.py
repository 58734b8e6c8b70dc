"""Mutation testing with mutmut 3 (``make mutation``): the core (issue 15 point 7) or a room.

Without ``--room`` the run covers the 8 core modules (:data:`CORE`) and their tests,
as the ``[tool.mutmut]`` section of pyproject.toml lists them. With ``--room ROOM``
(issue 23; ``make mutation ROOM=identify``) it covers every module of one room of
the package (:func:`room_modules`: ``src/scanvib/ROOM/**.py``; room ``base`` is the
top-level modules) against the room's tests (:func:`room_tests`: the mirror folder
``tests/ROOM/``, plus :data:`EXTRA_TESTS`), so that every module can be run, room by
room, in chunks that fit a CI job outside ``make test``. A room too big for one job
is split by module: ``--room sim:metrics,limit_cycle``; the chunks' results are
merged into the one report of the room.

Numba: the core run strips the ``@njit`` lines of the 8 modules and sets
``NUMBA_DISABLE_JIT=1`` (below). Outside the core the tests reach kernels that
plain Python cannot run (attribute assignment on a ``numpy.void`` record), so a
room runs with numba on by default (``--jit``; ``make mutation ROOM=... JIT=on``):
its compiled kernels stay unmutated (mutmut skips decorated functions) and the
rest is mutated. ``JIT=off`` strips the room's ``@njit`` lines as for the core,
for a room whose tests pass in plain Python.

Two steps, around ``mutmut run``:

``prepare --work DIR [--room ROOM]``
    Copies the working tree's ``src/``, ``tests/`` and ``pyproject.toml`` into
    ``DIR`` (outside the checkout, so that no mutated file is ever written under
    ``src/``) and removes the ``@njit(...)`` decorator lines of the mutated modules
    in that copy. With ``--room`` it rewrites the copy's ``[tool.mutmut]`` section
    (only) so that mutmut mutates the room's modules and runs the room's tests.
    mutmut 3 leaves every decorated function unmutated (its trampolines cannot
    wrap a decorator's result), and the run sets ``NUMBA_DISABLE_JIT=1``, under
    which ``njit`` returns the function unchanged: the copy computes exactly what
    the decorated source computes as plain Python, and its kernels can be mutated.
``refresh --work DIR``
    Copies the tests into a prepared ``DIR`` again, keeping its mutants and results,
    so that ``mutmut run NAME...`` re-judges the survivors against new tests.
``report --work DIR --out OUT [--room ROOM]``
    Reads mutmut's result files (``DIR/mutants/**/*.py.meta``) and writes
    ``OUT/mutation.json`` and ``OUT/mutation.md`` (a room: ``OUT/mutation-ROOM.json``
    and ``OUT/mutation-ROOM.md``, merged with the modules of earlier chunks): per
    module and overall, the killed, survived, timed-out, untested and total
    mutants and the kill rate,
    raw (killed / total) and net of the equivalent mutants listed in
    :data:`EQUIVALENT` (killed / (total - equivalent)). Prints the table.

Usage: ``python bench/mutation.py prepare --work /tmp/scanvib-mutation`` then, in
``DIR``, ``NUMBA_DISABLE_JIT=1 nice -n 15 mutmut run --max-children 1``, then
``python bench/mutation.py report --work DIR --out bench/results`` (add
``--room ROOM`` to both steps for a room); ``python bench/mutation.py rooms`` lists
the rooms, their modules and tests.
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

from mutation_equivalent import IMPORT_TIME, ROOM_EQUIVALENT  # bench/, next to this file

__all__ = [
    "CORE",
    "EQUIVALENT",
    "EXTRA_TESTS",
    "mutmut_section",
    "parse_room",
    "prepare",
    "refresh",
    "report",
    "room_modules",
    "room_tests",
    "rooms",
    "strip_njit",
    "summarise",
]

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "src/scanvib"
#: The room of the package's top-level modules (errors.py, version.py, ...).
BASE = "base"

#: Tests of a room outside its mirror folder ``tests/ROOM/`` (paths relative to the checkout).
EXTRA_TESTS: dict[str, tuple[str, ...]] = {
    BASE: ("tests/test_kernel_cache.py", "tests/test_api.py"),
    "config": ("tests/rig/test_sensors.py", "tests/rig/test_sensor_rates.py"),  # sensor_limits
    "suite": ("tests/studies/test_suite.py",),
}

#: What ``prepare`` writes into the work folder for ``report``: the room and numba's state.
_RUN_FILE = "scanvib-mutation-run.json"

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

EQUIVALENT.update(ROOM_EQUIVALENT)

#: Code that runs only with numba: the lookup of the compiled entry point
#: (``dispatcher.compile``), which plain Python skips, so its mutants cannot be judged
#: here ("needs numba"; they count as not killed in the raw and net rates).
NEEDS_NUMBA = (_DC + "_compiled_entry", _C + "_resolve__mutmut_6")


#: A numba decorator line of the core modules (optionally with a trailing comment).
_NJIT_LINE = re.compile(r"^[ \t]*@njit(\([^()]*\))?[ \t]*(#.*)?\n", re.MULTILINE)


def rooms(root: Path = ROOT) -> list[str]:
    """The rooms of the package: its sub-packages, and :data:`BASE` for the top-level modules.

    Examples
    --------
    >>> {"gateway", "config", "cli", BASE} <= set(rooms())
    True
    """
    package = root / PACKAGE
    subs = sorted(p.name for p in package.iterdir() if (p / "__init__.py").is_file())
    return [*subs, BASE]


def room_modules(room: str, root: Path = ROOT) -> list[str]:
    """The modules of ``room`` (paths relative to ``root``), sorted.

    Examples
    --------
    >>> room_modules("gateway")[:2]
    ['src/scanvib/gateway/__init__.py', 'src/scanvib/gateway/reading.py']
    >>> "src/scanvib/errors.py" in room_modules(BASE)
    True
    """
    if room not in rooms(root):
        raise SystemExit(f"unknown room {room!r}; rooms: {', '.join(rooms(root))}")
    package = root / PACKAGE
    found = package.glob("*.py") if room == BASE else (package / room).rglob("*.py")
    return sorted(str(p.relative_to(root)) for p in found)


def room_tests(room: str, root: Path = ROOT) -> list[str]:
    """The tests of ``room``: its mirror folder ``tests/ROOM/`` and :data:`EXTRA_TESTS`.

    Examples
    --------
    >>> room_tests("identify")
    ['tests/identify']
    >>> room_tests("config")[1:]  # sensor_limits is tested with the sensors
    ['tests/rig/test_sensors.py', 'tests/rig/test_sensor_rates.py']
    """
    mirror = [f"tests/{room}"] if (root / "tests" / room).is_dir() else []
    return [*mirror, *(t for t in EXTRA_TESTS.get(room, ()) if (root / t).exists())]


def parse_room(spec: str, root: Path = ROOT) -> tuple[str, list[str]]:
    """``ROOM`` or ``ROOM:MOD1,MOD2`` (a chunk): the room and the modules to mutate.

    Examples
    --------
    >>> parse_room("gateway:text")
    ('gateway', ['src/scanvib/gateway/text.py'])
    """
    room, _, names = spec.partition(":")
    modules = room_modules(room, root)
    if not names:
        return room, modules
    chosen = []
    for name in names.split(","):
        hits = [m for m in modules if Path(m).with_suffix("").name == name.strip()]
        if len(hits) != 1:
            raise SystemExit(f"room {room!r} has no module {name!r}")
        chosen += hits
    return room, chosen


def mutmut_section(modules: list[str], tests: list[str]) -> str:
    """The ``[tool.mutmut]`` section mutating ``modules`` and running ``tests``.

    Examples
    --------
    >>> print(mutmut_section(["src/scanvib/errors.py"], ["tests/x"]).splitlines()[2])
    only_mutate = ["*src/scanvib/errors.py"]
    """
    return "\n".join([
        "[tool.mutmut]",
        'source_paths = ["src/"]',
        f"only_mutate = {json.dumps(['*' + m for m in modules])}",
        'pytest_add_cli_args = ["-p", "no:cacheprovider", "-o", "addopts=", "-q"]',
        f"pytest_add_cli_args_test_selection = {json.dumps(tests)}",
        "use_git_change_detection = false",
        "",
    ])  # fmt: skip


def _with_section(pyproject: str, section: str) -> str:
    """``pyproject`` with its ``[tool.mutmut]`` section replaced by ``section``."""
    pattern = re.compile(r"^\[tool\.mutmut\]\n.*?(?=^\[|\Z)", re.MULTILINE | re.DOTALL)
    if not pattern.search(pyproject):
        return pyproject.rstrip("\n") + "\n\n" + section
    return pattern.sub(lambda _: section + "\n", pyproject, count=1)


def strip_njit(source: str) -> str:
    """The module source without its ``@njit(...)`` decorator lines.

    Examples
    --------
    >>> strip_njit("@njit(cache=True)  # hot\\ndef f(x):\\n    return x\\n")
    'def f(x):\\n    return x\\n'
    """
    return _NJIT_LINE.sub("", source)


def prepare(work: Path, room: str | None = None, *, jit: bool = False) -> None:
    """Fill ``work`` with a copy of the working tree whose mutated modules are undecorated.

    ``room`` (``ROOM`` or ``ROOM:MOD,...``): mutate that room's modules against its tests.
    ``jit``: keep the ``@njit`` lines (for a run with numba on, see :func:`main`).
    """
    if work.resolve().is_relative_to(ROOT):
        raise SystemExit(f"mutation work folder {work} is inside the checkout {ROOT}; use /tmp")
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.nbi", "*.nbc", ".hypothesis")
    for name in ("src", "tests"):
        shutil.copytree(ROOT / name, work / name, ignore=ignore)
    shutil.copy2(ROOT / "pyproject.toml", work / "pyproject.toml")
    modules = list(CORE)
    if room is not None:
        name, modules = parse_room(room)
        tests = room_tests(name)
        if not tests:
            raise SystemExit(f"room {name!r} has no tests (no tests/{name}/, no EXTRA_TESTS)")
        pyproject = work / "pyproject.toml"
        text = _with_section(pyproject.read_text(encoding="utf-8"), mutmut_section(modules, tests))
        pyproject.write_text(text, encoding="utf-8")
    for rel in () if jit else modules:
        path = work / rel
        path.write_text(strip_njit(path.read_text(encoding="utf-8")), encoding="utf-8")
    run = {"room": room, "jit": jit}
    (work / _RUN_FILE).write_text(json.dumps(run) + "\n", encoding="utf-8")
    state = "decorated (numba on)" if jit else "undecorated"
    print(f"prepared {work} ({len(modules)} modules {state})")


def refresh(work: Path) -> None:
    """Copy the working tree's tests into a prepared ``work`` again (its mutants are kept).

    For a second ``mutmut run NAMES...`` over the survivors after new tests were added
    (``make mutation ROOM=... KEEP=1 MUTANTS="..."``). mutmut 3.10 then marks every other
    mutant whose tests changed as not checked: run the whole room again for a clean report.
    """
    if not (work / "mutants").is_dir():
        raise SystemExit(f"{work} holds no mutmut run; run prepare and mutmut run first")
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", ".hypothesis")
    for dest in (work / "tests", work / "mutants" / "tests"):
        shutil.copytree(ROOT / "tests", dest, ignore=ignore, dirs_exist_ok=True)
    print(f"refreshed the tests of {work}")


def _status(code: int | None) -> str:
    """mutmut's name for a mutant's exit code (killed, survived, timeout, ...)."""
    from mutmut.stats import status_by_exit_code

    return status_by_exit_code[code]


def _rates(row: dict) -> None:
    """Add the raw, net and reachable kill rates to a row of counts."""
    total, killed = row["total"], row["killed"] + row["timeout"]
    row["raw_rate"] = killed / total if total else None
    net = total - row["equivalent"]
    row["net_rate"] = killed / net if net else None
    reachable = net - row["needs numba"]
    row["reachable_rate"] = killed / reachable if reachable else None


_KEYS = ("killed", "survived", "timeout", "no tests", "other", "equivalent", "needs numba")


def _overall(modules: list[dict]) -> dict:
    """The sums of the modules' counts, with their rates."""
    overall = {key: sum(m[key] for m in modules) for key in (*_KEYS, "total")}
    _rates(overall)
    return overall


def summarise(work: Path, modules_of: list[str] | None = None) -> dict:
    """Counts per module (default: :data:`CORE`) and overall from the ``.meta`` files."""
    modules = []
    survivors: dict[str, list[str]] = {}
    for rel in CORE if modules_of is None else modules_of:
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
            elif name.startswith(NEEDS_NUMBA + IMPORT_TIME):
                needs_numba += 1
            else:
                survivors.setdefault(rel, []).append(name)
        modules.append(
            {"module": rel, **counts, "equivalent": equivalent, "needs numba": needs_numba,
             "total": len(codes)}
        )  # fmt: skip
    for row in modules:
        _rates(row)
    names = {
        m["module"].removeprefix("src/").removesuffix(".py").replace("/", ".") for m in modules
    }
    run = work / _RUN_FILE
    jit = json.loads(run.read_text(encoding="utf-8"))["jit"] if run.exists() else False
    return {
        "jit": jit,
        "date": dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "tool": f"mutmut {version('mutmut')}",
        "modules": modules,
        "overall": _overall(modules),
        "equivalent": {k: v for k, v in EQUIVALENT.items() if k.rsplit(".x", 1)[0] in names},
        "survivors": survivors,
    }


def merge(old: dict, new: dict, order: list[str]) -> dict:
    """``new`` with the modules of ``old`` it did not measure (an earlier chunk) kept."""
    measured = {m["module"] for m in new["modules"]}
    rows = {m["module"]: m for m in old.get("modules", []) if m["module"] not in measured}
    rows.update({m["module"]: m for m in new["modules"]})
    modules = [rows[m] for m in order if m in rows]
    survivors = {k: v for k, v in old.get("survivors", {}).items() if k not in measured}
    survivors.update(new["survivors"])
    return {
        **new,
        "modules": modules,
        "overall": _overall(modules),
        "equivalent": {**old.get("equivalent", {}), **new["equivalent"]},
        "survivors": {m: survivors[m] for m in order if m in survivors},
    }


def _pct(rate: float | None) -> str:
    return "-" if rate is None else f"{100 * rate:.1f} %"


def markdown(summary: dict, room: str | None = None) -> str:
    """The report as a Markdown table (timeouts count as killed)."""
    if room is None:
        title, command = "the core (issue 15 point 7)", "`make mutation`"
    else:
        title, command = f"room `{room}` (issue 23)", f"`make mutation ROOM={room}`"
    lines = [
        f"# Mutation testing of {title}",
        "",
        f"{summary['tool']}, {summary['date']}, {command} ("
        + (
            "numba on: the room's compiled kernels are not mutated"
            if summary.get("jit")
            else "NUMBA_DISABLE_JIT=1, plain-Python kernels"
        )
        + "). Raw rate = (killed + timeout) / total; net rate = the "
        "same over total − equivalent (listed below); reachable also leaves out the "
        "mutants of code that needs numba (the compiled entry-point lookup) or runs only at "
        "import (column 'needs numba'; `IMPORT_TIME` in bench/mutation_equivalent.py), "
        "which count as "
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
    if room is not None:
        missing = [
            m for m in room_modules(room) if m not in {r["module"] for r in summary["modules"]}
        ]
        if missing:
            lines += ["", "## Modules not run yet", ""] + [f"- {m}" for m in missing]
    if summary["survivors"]:
        lines += ["", "## Survivors and untested (`mutmut show NAME` in the work folder)", ""]
        for module, names in summary["survivors"].items():
            lines += [f"- {module}: " + ", ".join(f"`{n}`" for n in names)]
    return "\n".join(lines) + "\n"


def report(work: Path, out: Path, room: str | None = None) -> dict:
    """Write ``out/mutation[-ROOM].json`` and ``.md``; print the table.

    A room's report keeps the modules of its earlier chunks that this run did not measure.
    """
    if room is None:
        stem, summary, name = "mutation", summarise(work), None
    else:
        name, modules = parse_room(room)
        stem, summary = f"mutation-{name}", summarise(work, modules)
        previous = out / f"{stem}.json"
        if previous.exists():
            old = json.loads(previous.read_text(encoding="utf-8"))
            summary = merge(old, summary, room_modules(name))
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{stem}.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    text = markdown(summary, name)
    (out / f"{stem}.md").write_text(text, encoding="utf-8")
    print(text)
    return summary


def main(argv: list[str] | None = None) -> int:
    """Command line: ``prepare``, ``refresh``, ``report`` or ``rooms``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("step", choices=("prepare", "refresh", "report", "rooms"))
    parser.add_argument("--work", type=Path, default=Path("/tmp/scanvib-mutation"))
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results")
    parser.add_argument("--room", help="ROOM or ROOM:MOD1,MOD2 (default: the core modules)")
    parser.add_argument(
        "--jit",
        action="store_true",
        help="keep the @njit lines: the run keeps numba on (the kernels stay unmutated)",
    )
    args = parser.parse_args(argv)
    if args.step == "prepare":
        prepare(args.work, args.room or None, jit=args.jit)
    elif args.step == "refresh":
        refresh(args.work)
    elif args.step == "report":
        report(args.work, args.out, args.room or None)
    else:
        for room in rooms():
            tests = " ".join(room_tests(room)) or "(no tests)"
            print(f"{room}: {len(room_modules(room))} modules; tests: {tests}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

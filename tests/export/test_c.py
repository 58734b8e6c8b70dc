"""``scanvib export-c``: the generated C compiles strictly and replays the Python vectors."""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from scanvib.cli import main
from scanvib.config.params import PRESETS, Config
from scanvib.discrete.controller import Controller
from scanvib.discrete.sampled import design_discrete
from scanvib.errors import ParameterError
from scanvib.export.c import PRECISIONS, VECTOR_COLUMNS, export_c
from scanvib.export.selfcheck import CheckResult, emulate, emulated_check, refuse

GCC = shutil.which("gcc")
#: Under CI (``CI`` set) a missing compiler fails these tests instead of skipping them:
#: ``.ci/run`` installs gcc and clang.
IN_CI = bool(os.environ.get("CI"))
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]
needs_gcc = pytest.mark.skipif(
    GCC is None and not IN_CI, reason="gcc is not installed: cannot compile the C"
)
COMPILERS = [
    "gcc",
    pytest.param(
        "clang",
        marks=pytest.mark.skipif(
            shutil.which("clang") is None and not IN_CI, reason="clang is not installed"
        ),
    ),
]


def read_vectors(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(offsets, data) of a vectors.csv: ``# offsets`` comment, header, numeric rows."""
    lines = path.read_text().splitlines()
    off = next(line for line in lines if line.startswith("# offsets")).split()[2:]
    rows = [line for line in lines if not line.startswith("#")]
    assert tuple(rows[0].split(",")) == VECTOR_COLUMNS
    data = np.array([[float(x) for x in line.split(",")] for line in rows[1:]])
    return np.array([float(item.split("=")[1]) for item in off]), data


def build(folder: Path, cc: str = "gcc", *flags: str) -> Path:
    """Compile the export's test program with its controller; return the executable."""
    exe = folder / f"test_vectors_{cc}"
    cmd = [cc, *STRICT, "-O2", *flags, "-o", str(exe), "test_vectors.c", "scanvib_ctrl.c", "-lm"]
    done = subprocess.run(cmd, cwd=folder, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return exe


def replay(exe: Path, vectors: Path) -> tuple[int, str]:
    done = subprocess.run([str(exe), str(vectors)], capture_output=True, text=True, timeout=60)
    return done.returncode, done.stdout + done.stderr


def max_error(output: str) -> float:
    return float(re.search(r"max error (\S+)", output).group(1))  # type: ignore[union-attr]


@pytest.fixture(scope="module")
def exports(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The default export (preset mems, 1 kHz) in both precisions."""
    out = {}
    for name in PRECISIONS:
        out[name] = tmp_path_factory.mktemp(name) / "ctrl"
        export_c(PRESETS["mems"], out[name], sample_rate=1000.0, precision=name)
    return out


@needs_gcc
@pytest.mark.parametrize("cc", COMPILERS)
@pytest.mark.parametrize("precision", list(PRECISIONS))
def test_generated_code_compiles_strictly(
    exports: dict[str, Path], cc: str, precision: str
) -> None:
    folder = exports[precision]
    build(folder, cc)
    # The controller alone: stricter still, no double arithmetic in the float32 build, no
    # undefined symbols (nothing beyond <math.h>, here all inlined) and no writable globals.
    extra = ["-Wconversion", "-Wshadow", "-Wdouble-promotion", "-Wmissing-prototypes"]
    obj = folder / f"ctrl_{cc}.o"
    done = subprocess.run([cc, *STRICT, *extra, "-O0", "-c", "scanvib_ctrl.c", "-o", str(obj)],
                          cwd=folder, capture_output=True, text=True)  # fmt: skip
    assert done.returncode == 0, done.stderr
    if shutil.which("nm"):
        symbols = subprocess.run(["nm", str(obj)], capture_output=True, text=True).stdout
        undefined = {line.split()[-1] for line in symbols.splitlines() if " U " in line}
        assert undefined <= {"fabs", "fabsf"}, undefined
        kinds = {line.split()[-2] for line in symbols.splitlines() if len(line.split()) == 3}
        assert not kinds & {"D", "d", "B", "b", "C"}, symbols  # no data or bss: only consts


@needs_gcc
@pytest.mark.parametrize("precision", list(PRECISIONS))
def test_c_replays_the_python_vectors(exports: dict[str, Path], precision: str) -> None:
    folder = exports[precision]
    code, output = replay(build(folder), folder / "vectors.csv")
    assert code == 0 and output.startswith("PASS"), output
    assert "fault-flag mismatches 0" in output
    manifest = json.loads((folder / "manifest.json").read_text())
    if precision == "float64":
        assert max_error(output) <= 1e-12  # the same operations in the same order
    else:
        estimate = manifest["float32_error_estimate"]
        # The first-order rounding model bounds the measured error (within 50x: it explains
        # it) and sits far below the bound.
        tolerance = PRECISIONS[precision].tolerance
        assert 0.02 * estimate < max_error(output) <= estimate <= 0.1 * tolerance
    assert manifest["self_check"]["passed"] and manifest["self_check"]["method"] == "gcc"


@needs_gcc
def test_a_changed_parameter_changes_the_constants_and_fails_the_old_vectors(
    exports: dict[str, Path], tmp_path: Path
) -> None:
    old = exports["float64"]
    new = tmp_path / "beta170"
    export_c(PRESETS["mems"].with_values("controller", beta=170.0), new, sample_rate=1000.0)
    table = re.compile(r"static const scanvib_real AD\[6\]\[6\] = \{.*?\};", re.S)
    old_ad = table.search((old / "scanvib_ctrl.c").read_text())
    new_ad = table.search((new / "scanvib_ctrl.c").read_text())
    assert old_ad and new_ad and old_ad.group(0) != new_ad.group(0)
    exe = build(new)
    assert replay(exe, new / "vectors.csv")[0] == 0  # the new code passes its own vectors
    code, output = replay(exe, old / "vectors.csv")
    assert code == 1 and output.splitlines()[-1].startswith("FAIL"), output
    assert max_error(output) > 1e-6


def test_vectors_hold_saturation_and_a_flagged_fault(exports: dict[str, Path]) -> None:
    folder = exports["float64"]
    manifest = json.loads((folder / "manifest.json").read_text())
    offsets, data = read_vectors(folder / "vectors.csv")
    t, u, fault, saturated = data[:, 0], data[:, 5], data[:, 6], data[:, 7]
    u_max, counts = manifest["parameters"]["actuator"]["u_max"], manifest["vectors"]
    assert "u_max" in manifest["notes"][0]  # the preset has none: the export chose one
    assert saturated.sum() >= 10 and np.all(np.abs(u[saturated == 1]) == u_max)
    assert np.all(np.abs(u) <= u_max) and counts["saturated"] == saturated.sum()
    fault_start = manifest["vector_scenario"]["faults"]["start"]
    assert counts["fault_flagged"] == fault.sum() > 0
    k0 = round(fault_start * 1000.0)  # the sample where the kernel injects the fault
    assert fault[:k0].max() == 0 and fault[k0] == 1 and t[k0] == pytest.approx(fault_start)
    assert np.count_nonzero(offsets) == 2  # the MEMS offsets were calibrated and are used
    # The vectors replay through the Python Controller, bit for bit (one implementation).
    ctrl = Controller(design_discrete(PRESETS["mems"].with_values("actuator", u_max=u_max)))
    ctrl.offsets[:] = offsets
    for row in data:
        assert ctrl.step(*row[1:5]) == row[5] and ctrl.fault == row[6]


@needs_gcc
@pytest.mark.parametrize(
    "argv",
    [
        ["--preset", "paper", "--sample-rate", "1000"],  # no spike check: a NaN fault
        ["--controller", "rig"],  # the rig controller (scanvib design's kind), same C code
        ["--set", "faults.kind=stuck", "--set", "faults.signal=drive_acc", "--float32"],
        # clipped readings at ±0.8 m/s² repeat without being stuck (the CLIP table of the C)
        ["--set", "sensors.drive_acc_range=0.8", "--set", "sensors.head_acc_range=0.8"],
        [
            "--set",
            "faults.kind=dropout",
            "--set",
            "actuator.rate_max=20",
            "--feedforward",
            "--set",
            "controller.delay=true",
            "--set",
            "controller.offset_tracking=2",
        ],
    ],
)
def test_cli_exports_other_designs_that_replay(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, argv: list[str]
) -> None:
    out = tmp_path / "ctrl"
    assert main(["export-c", "--out", str(out), *argv]) == 0
    stdout = capsys.readouterr().out
    assert "vectors" in stdout and "fault-flagged" in stdout and "self-check: PASS" in stdout
    _, data = read_vectors(out / "vectors.csv")
    assert data[:, 6].sum() > 0 and data[:, 7].sum() > 0
    if (
        "nan"
        in json.loads((out / "manifest.json").read_text())["vector_scenario"]["faults"].values()
    ):
        assert np.isnan(data[:, 3]).any()  # NaN readings round-trip through the CSV into C
    code, output = replay(build(out), out / "vectors.csv")
    assert code == 0, output


@needs_gcc
def test_c_calibrate_matches_controller_calibrate(exports: dict[str, Path]) -> None:
    folder = exports["float64"]
    rng = np.random.default_rng(1)
    drive, head = 0.49 + 0.01 * rng.standard_normal(500), -0.5 + 0.01 * rng.standard_normal(500)
    drive[[3, 7]], head[11] = np.nan, np.inf
    values = ", ".join(f"{x:.17g}".replace("nan", "NAN").replace("inf", "INFINITY")
                       for x in (*drive, *head))  # fmt: skip
    (folder / "cal.c").write_text(
        '#include <math.h>\n#include <stdio.h>\n#include "scanvib_ctrl.h"\n'
        f"static const double x[1000] = {{{values}}};\n"
        "int main(void) { scanvib_ctrl_state s; scanvib_real nan2[2];\n"
        "  scanvib_ctrl_init(&s); scanvib_ctrl_calibrate(&s, x, x + 500, 500);\n"
        "  nan2[0] = NAN; nan2[1] = NAN; scanvib_ctrl_calibrate(&s, nan2, nan2, 2);\n"
        '  printf("%.17g %.17g\\n", s.offset[0], s.offset[1]); return 0; }\n'
    )
    exe = folder / "cal"
    subprocess.run([GCC, *STRICT, "-o", str(exe), "cal.c", "scanvib_ctrl.c", "-lm"], cwd=folder,
                   check=True)  # fmt: skip
    c_offsets = [float(x) for x in subprocess.run([str(exe)], capture_output=True, text=True,
                                                  check=True).stdout.split()]  # fmt: skip
    ctrl = Controller(design_discrete(PRESETS["mems"]))
    ctrl.calibrate(drive, head)
    ctrl.calibrate([np.nan], [np.nan])  # no finite reading: the offsets stay
    assert c_offsets == pytest.approx(list(ctrl.offsets), rel=1e-14)


@needs_gcc
def test_c_step_survives_a_nan_command_like_python(exports: dict[str, Path]) -> None:
    """A non-finite command is a fault; both implementations hold the last finite one."""
    folder = exports["float64"]
    (folder / "nancmd.c").write_text(
        '#include <math.h>\n#include <stdio.h>\n#include "scanvib_ctrl.h"\n'
        "int main(void) { scanvib_ctrl_state s; int k; scanvib_real u = 0;\n"
        "  scanvib_ctrl_init(&s);\n"
        "  for (k = 0; k < 40; ++k) u = scanvib_ctrl_step(&s, 0.0, 0.0, 0.0,\n"
        "      k == 20 ? NAN : 0.06);\n"
        '  printf("%.17g %d\\n", u, scanvib_ctrl_fault(&s)); return 0; }\n'
    )
    exe = folder / "nancmd"
    subprocess.run([GCC, *STRICT, "-o", str(exe), "nancmd.c", "scanvib_ctrl.c", "-lm"],
                   cwd=folder, check=True)  # fmt: skip
    u_c, flag_c = subprocess.run([str(exe)], capture_output=True, text=True,
                                 check=True).stdout.split()  # fmt: skip
    ctrl = Controller(design_discrete(PRESETS["mems"]))
    for k in range(40):
        u = ctrl.step(0.0, 0.0, 0.0, float("nan") if k == 20 else 0.06)
    assert np.isfinite(u) and float(u_c) == u and int(flag_c) == int(ctrl.fault)


def test_readme_and_manifest_document_the_export(exports: dict[str, Path]) -> None:
    folder = exports["float32"]
    readme = (folder / "README.md").read_text()
    needed = ["m/s²", "Call order", "scanvib_ctrl_calibrate", "TIMER_IRQHandler", "1000 Hz",
              "cc -std=c99 -O2 -o test_vectors", "multiply-adds", "u_max"]  # fmt: skip
    for text in needed:
        assert text in readme, text
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["precision"] == "float32" and manifest["sample_rate_hz"] == 1000.0
    for name, digest in manifest["sha256"].items():
        assert hashlib.sha256((folder / name).read_bytes()).hexdigest() == digest
    header = (folder / "scanvib_ctrl.h").read_text()
    assert "typedef float scanvib_real;" in header and manifest["design_id"] in header


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--sample-rate", "0"], "out of range"),
        (["--sample-rate", "-5"], "out of range"),
        (["--sample-rate", "nan"], "out of range"),
        (["--sample-rate", "abc"], "invalid"),
        (["--sample-rate", "500"], "too low for the design: fastest closed-loop pole"),
        (["--alpha", "200", "--sample-rate", "402"], "the sampled loop is unstable"),
        (["--T", "0.01"], "unstable at any sample rate"),
        # the vector run's size (paper: ideal sensors, no encoder-resolution limit on the rate)
        (["--preset", "paper", "--sample-rate", "1e12"], "controller.sample_rate = 1e+12 Hz"),
        (["--preset", "paper"], "continuous"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_writes_nothing(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, argv: list[str], message: str
) -> None:
    out = tmp_path / "new" / "ctrl"
    assert main(["export-c", "--out", str(out), *argv]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1 and message in captured.err
    assert not (tmp_path / "new").exists()


def test_unwritable_folder_is_one_line_exit_2(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["export-c", "--out", str(blocker / "ctrl")]) == 2
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1 and "not writable" in captured.err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_a_rate_at_the_edge_warns_on_stderr(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    assert (
        main(["export-c", "--out", str(tmp_path / "c"), "--alpha", "200", "--sample-rate", "603"])
        == 0
    )
    assert "warning: at 603 Hz one sample of computation delay" in capsys.readouterr().err


#: β = 240 1/s, 1.5 times the paper's: the largest β (in steps of 20) the 1 kHz rule accepts.
HIGH_BETA = 240.0
RATE_DESIGNS = {
    "paper": PRESETS["paper"],
    "mems": PRESETS["mems"],
    "high-beta": PRESETS["paper"].with_values("controller", beta=HIGH_BETA),
}
DIRECT32 = replace(PRECISIONS["float32"], delta=False)  # c = A_d c + B_d m, before issue 15


def short(config: Config) -> Config:
    """1 s of vectors: 1000 to 10000 of them, saturation and a fault included."""
    return config.with_values("simulation", duration=1.0, window_start=0.2)


@needs_gcc
@pytest.mark.parametrize("rate", [1000.0, 2000.0, 4000.0, 10000.0])
@pytest.mark.parametrize("name", list(RATE_DESIGNS))
def test_float32_holds_its_bound_at_every_rate(tmp_path: Path, name: str, rate: float) -> None:
    out = tmp_path / "ctrl"
    _, v = export_c(short(RATE_DESIGNS[name]), out, sample_rate=rate, precision="float32")
    code, output = replay(build(out), out / "vectors.csv")
    assert code == 0 and output.startswith("PASS") and "mismatches 0" in output, output
    assert v.summary["saturated"] > 0 and v.summary["fault_flagged"] > 0
    manifest = json.loads((out / "manifest.json").read_text())
    estimate, tolerance = manifest["float32_error_estimate"], PRECISIONS["float32"].tolerance
    assert max_error(output) <= estimate <= 0.1 * tolerance
    # The model is one the direct form (A_d rounded: its slow poles move by ε) breaks at
    # every rate, by more than 4x: this test fails without the delta form.
    direct = emulated_check(design_discrete(v.config), DIRECT32, v.data, v.offsets)
    assert direct.max_error > 4 * estimate


def _c_outputs(folder: Path, data: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """u of every row of ``data`` from the compiled step, exactly (C99 hex floats)."""
    np.savetxt(folder / "inputs.txt", data[:, 1:5], fmt="%.17g")
    (folder / "dump.c").write_text(
        '#include <stdio.h>\n#include <stdlib.h>\n#include "scanvib_ctrl.h"\n'
        "int main(int argc, char **argv) { double m[4]; scanvib_ctrl_state s;\n"
        '  FILE *f = fopen(argv[1], "r"); (void)argc; scanvib_ctrl_init(&s);\n'
        "  scanvib_ctrl_set_offsets(&s, (scanvib_real)strtod(argv[2], NULL),\n"
        "                           (scanvib_real)strtod(argv[3], NULL));\n"
        '  while (fscanf(f, "%lf %lf %lf %lf", m, m + 1, m + 2, m + 3) == 4)\n'
        '    printf("%a\\n", (double)scanvib_ctrl_step(&s, (scanvib_real)m[0],\n'
        "      (scanvib_real)m[1], (scanvib_real)m[2], (scanvib_real)m[3]));\n"
        "  fclose(f); return 0; }\n"
    )
    exe = folder / "dump"
    subprocess.run([GCC or "gcc", *STRICT, "-O2", "-o", str(exe), "dump.c", "scanvib_ctrl.c",
                    "-lm"], cwd=folder, check=True)  # fmt: skip
    args = [str(exe), "inputs.txt", *(repr(float(x)) for x in offsets)]
    text = subprocess.run(args, cwd=folder, capture_output=True, text=True, check=True).stdout
    return np.array([float.fromhex(x) for x in text.split()])


@needs_gcc
@pytest.mark.parametrize(
    ("name", "precision", "rate"),
    [("mems", "float32", 4000.0), ("rig", "float32", 1000.0), ("paper", "float64", 2000.0)],
)
def test_numpy_emulation_is_the_compiled_step(
    tmp_path: Path, name: str, precision: str, rate: float
) -> None:
    base = PRESETS["mems"].with_values("controller", kind="rig") if name == "rig" else None
    out = tmp_path / "ctrl"
    _, v = export_c(short(base or RATE_DESIGNS[name]), out, sample_rate=rate,
                    precision=precision)  # fmt: skip
    design, prec = design_discrete(v.config), PRECISIONS[precision]
    emulated = emulate(design, prec, v.data, v.offsets)
    compiled = _c_outputs(out, v.data, v.offsets)
    assert compiled.shape == emulated.u.shape and np.array_equal(compiled, emulated.u)
    assert np.array_equal(emulated.fault, v.data[:, 6] != 0.0)
    if precision == "float64":  # the C's double step is Python's
        assert np.array_equal(emulated.u, v.data[:, 5])
    else:  # float32: rounded outputs, yet within the bound of u_max
        assert np.array_equal(emulated.u, emulated.u.astype(np.float32))
        assert 0 < np.max(np.abs(emulated.u - v.data[:, 5])) <= 1e-3 * design.u_max


def test_export_without_a_compiler_emulates_and_records_it(tmp_path: Path) -> None:
    out = tmp_path / "ctrl"
    _, v = export_c(short(PRESETS["mems"]), out, sample_rate=4000.0, precision="float32",
                    compiler=None)  # fmt: skip
    check = json.loads((out / "manifest.json").read_text())["self_check"]
    assert check["method"] == "numpy float32 emulation" and check["passed"]
    assert check["emulated_because"] == "no compiler asked for"
    # The verdict is the error of the vectors, recomputed here from the emulated outputs.
    design = design_discrete(v.config)
    u = emulate(design, PRECISIONS["float32"], v.data, v.offsets).u
    assert check["max_error"] == np.max(np.abs(u - v.data[:, 5])) / design.u_max
    assert "numpy float32 emulation" in (out / "README.md").read_text()


@pytest.mark.parametrize("compiler", [pytest.param("auto", marks=needs_gcc), None])
def test_a_failing_self_check_is_one_line_exit_2_and_writes_nothing(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
    compiler: str | None,
) -> None:  # fmt: skip
    if compiler is None:
        monkeypatch.setenv("PATH", "")  # no compiler on PATH: the emulation decides
        monkeypatch.delenv("CC", raising=False)
    # float32 errs by ~1e-5 of u_max: a bound of 1e-7 must refuse the export
    monkeypatch.setitem(PRECISIONS, "float32", replace(PRECISIONS["float32"], tolerance=1e-7))
    out = tmp_path / "new" / "ctrl"
    argv = ["export-c", "--out", str(out), "--float32", "--sample-rate", "2000",
            "--set", "simulation.duration=1", "--set", "simulation.window_start=0.2"]  # fmt: skip
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1, captured.err
    err = captured.err
    assert "controller.sample_rate = 2000 Hz with precision = float32" in err
    assert "misses its own test vectors" in err and "allowed: an error <= 1e-07" in err
    assert ("numpy float32 emulation" in err) == (compiler is None)
    assert not (tmp_path / "new").exists()


def test_refuse_names_rate_precision_and_the_mismatch() -> None:
    prec = PRECISIONS["float32"]
    refuse(CheckResult("gcc", 1e-5, 0, True), prec, 4000.0)  # passed: no error
    with pytest.raises(ParameterError, match=r"4000 Hz with precision = float32: .*1 fault flags"):
        refuse(CheckResult("gcc", 1e-5, 1, False), prec, 4000.0)

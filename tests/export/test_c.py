"""``scanvib export-c``: the generated C compiles strictly and replays the Python vectors."""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from scanvib.cli import main
from scanvib.config.params import PRESETS
from scanvib.discrete.controller import Controller
from scanvib.discrete.sampled import design_discrete
from scanvib.export.c import PRECISIONS, VECTOR_COLUMNS, export_c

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
        # The a-priori estimate explains the measured error and sits below the bound.
        assert 0.1 * estimate < max_error(output) <= 3 * estimate < PRECISIONS[precision].tolerance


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
    assert "vectors" in stdout and "fault-flagged" in stdout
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
        (["--sample-rate", "1e12"], "controller.sample_rate = 1e+12 Hz"),  # the vector run's size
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

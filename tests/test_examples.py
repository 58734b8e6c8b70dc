"""The scripts in ``examples/`` run, stay inside their folder, and print numbers that hold up.

Each script runs as a user would run it (a fresh ``python`` process, the
public API only). Where it prints something that can be judged without
scanvib, the test judges it independently: the steady-state speed error of
Eq. (17) and the passive drive's speed against their closed forms, G_s's
coefficients against Eq. (14) and its stability against the roots of the
quartic, margins against their definitions, identified parameters against
the rig's true plant, and the exported C code by compiling and running its
own test vectors.
"""

from __future__ import annotations

import ast
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SCRIPTS = sorted(p.name for p in EXAMPLES.glob("*.py"))

#: Table 2 of the paper (the ``paper`` preset), written out here, not read from scanvib.
BT_MT, CT_MT, KS_MS, CS_MS = 0.55, 0.55, 2518.0, 1.88
ALPHA, T, BETA, V_D = 60.0, 0.1, 160.0, 0.05
DURATION = 3.0


def run_example(name: str, *args: str, cwd: Path) -> str:
    """Run ``examples/name`` in a fresh interpreter in ``cwd``; its stdout."""
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / name), *args],
        cwd=cwd, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, f"{name} failed:\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


def values(text: str) -> dict[str, str]:
    """``key = value`` lines of an example's output (the first word after ``=``)."""
    out = {}
    for line in text.splitlines():
        m = re.match(r"^(.+?) = (\S+)", line)
        if m:
            out[m.group(1)] = m.group(2)
    return out


def steady_speed_error(beta: float, ct_mt: float = CT_MT) -> float:
    """Final speed error of Eq. (17) without integral action: −(c_t/m_t)/(β + c_t/m_t)·V_d."""
    return -ct_mt / (beta + ct_mt) * V_D


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An empty working folder; a script must write nothing into it unless given it."""
    return tmp_path_factory.mktemp("examples-cwd")


def test_there_are_at_least_five_examples_with_docstrings() -> None:
    assert len(SCRIPTS) >= 5
    for name in SCRIPTS:
        tree = ast.parse((EXAMPLES / name).read_text(encoding="utf-8"))
        doc = ast.get_docstring(tree)
        assert doc and len(doc.split()) > 20, f"{name}: say what the example shows"


@pytest.mark.parametrize("name", SCRIPTS)
def test_examples_use_only_the_public_api(name: str) -> None:
    tree = ast.parse((EXAMPLES / name).read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("scanvib"):
            assert node.module == "scanvib", f"{name}: from {node.module} import ..."
        if isinstance(node, ast.Import):
            for alias in node.names:
                assert not alias.name.startswith("scanvib."), f"{name}: import {alias.name}"


def test_paper_section4(workdir: Path) -> None:
    out = run_example("paper_section4.py", cwd=workdir)
    number = r"([-+]?\d[\d.]*e[-+]\d+)"
    rows = {
        name: (float(vib), float(error))
        for name, vib, error in re.findall(rf"^(beta_\S+|passive) +{number} +{number}", out, re.M)
    }
    assert set(rows) == {"beta_5", "beta_10", "beta_160", "passive"}
    vib = {k: v[0] for k, v in rows.items()}
    # Section 4: vibration shrinks as β grows, and the passive drive vibrates far more.
    assert vib["beta_5"] > vib["beta_10"] > vib["beta_160"] > 0
    assert vib["passive"] > 10 * vib["beta_160"]
    # Eq. (17) has no integral action: the closed-form steady-state speed error.
    for beta in (5.0, 10.0, 160.0):
        error = rows[f"beta_{beta:g}"][1]
        assert error == pytest.approx(steady_speed_error(beta), rel=0.02)
    # The passive drive obeys Eq. (1) alone: ẋ_t = V_d (1 − exp(−(c_t/m_t) t)) for matched u.
    assert rows["passive"][1] == pytest.approx(-V_D * math.exp(-CT_MT * DURATION), rel=0.01)
    ratio = float(values(out)["passive / controlled (beta 160) vib_rms"])
    assert ratio == pytest.approx(vib["passive"] / vib["beta_160"], rel=1e-3)
    assert not any(workdir.iterdir())


def routh_stable(a1: float, a2: float, a3: float, a4: float) -> bool:
    """Is s⁴ + a4 s³ + a3 s² + a2 s + a1 Hurwitz? Judged by its roots (numpy)."""
    return bool(np.all(np.roots([1.0, a4, a3, a2, a1]).real < 0))


def test_check_stability(workdir: Path) -> None:
    out = run_example("check_stability.py", cwd=workdir)
    v = values(out)
    poles = [
        complex(float(m.group(1)), float(m.group(2)))
        for m in re.finditer(r"^pole = (\S+) ([-+]\S+)j", out, re.M)
    ]
    assert len(poles) >= 4
    assert v["stable"] == str(all(p.real < 0 for p in poles))
    assert float(v["max_real_part"]) == pytest.approx(max(p.real for p in poles), rel=1e-5)
    assert float(v["dominant_pole"]) == pytest.approx(max(p.real for p in poles), rel=1e-5)
    # Delay margin = phase margin / gain-crossover frequency.
    pm, wc = float(v["phase_margin"]), float(v["gain_crossover"])
    assert float(v["delay_margin"]) == pytest.approx(math.radians(pm) / wc, rel=1e-4)
    # G_s of Eq. (14), from Table 2 and the design.
    expected = {
        "A1": KS_MS / T**2,
        "A2": 2 * KS_MS / T + CS_MS / T**2,
        "A3": KS_MS + 2 * CS_MS / T + 1 / T**2,
        "A4": CS_MS + ALPHA + 2 / T,
    }
    coeffs = {k: float(v[k]) for k in expected}
    for k, value in expected.items():
        assert coeffs[k] == pytest.approx(value, rel=1e-9), k
    assert v["gs_stable"] == str(routh_stable(*coeffs.values()))
    # Either side of the α boundary the verdict flips.
    sides = re.findall(r"^alpha = (\S+): stable = (\w+), max_real_part = (\S+)", out, re.M)
    assert [s[1] for s in sides] == ["True", "False"]
    assert float(sides[0][2]) < 0 < float(sides[1][2])
    # The counter-example: every A_i > 0, and the quartic still has a root in the right half.
    line = next(x for x in out.splitlines() if x.startswith("counter-example alpha"))
    a = [float(x) for x in re.findall(r"A\d = (\S+?)(?:,|$)", line)]
    a40 = {"A1": KS_MS / 0.005**2, "A4": CS_MS + 40.0 + 2 / 0.005}
    assert a[0] == pytest.approx(a40["A1"], rel=1e-4) and a[3] == pytest.approx(a40["A4"])
    assert all(x > 0 for x in a) and not routh_stable(*a)
    assert v["counter-example gs_stable"] == "False"
    assert not any(workdir.iterdir())


def test_sweep_and_tune(workdir: Path) -> None:
    from scanvib import PRESETS, compute_metrics, simulate
    from scanvib.suite import suite_base

    out = run_example("sweep_and_tune.py", cwd=workdir)
    grid = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 5 and re.fullmatch(r"[\d.]+", parts[0]):
            grid[float(parts[0]), float(parts[1])] = [float(x) for x in parts[2:]]
    assert len(grid) == 9
    # The batch gives what single runs give (checked on the corners of the grid).
    base = PRESETS["paper"]
    for alpha, beta in [(30.0, 10.0), (120.0, 160.0), (60.0, 160.0)]:
        m = compute_metrics(simulate(base.with_values("controller", alpha=alpha, beta=beta)))
        vib, _, error = grid[alpha, beta]
        assert vib == pytest.approx(m["vib_rms"], rel=1e-8)
        assert error == pytest.approx(m["speed_error_final"], rel=1e-8)
    # The paper's design (α = 60, β = 160) has the closed-form steady-state speed error.
    assert grid[60.0, 160.0][2] == pytest.approx(steady_speed_error(160.0), rel=0.02)
    # The search: the start is the suite rig's (mems) α, β, T, Table 2's values; the tuned
    # design is inside the box and no worse than the start on the same 9 seeds.
    found = {
        m.group(1): m.groups()[1:]
        for m in re.finditer(
            r"^(tuned|start): alpha = (\S+), beta = (\S+), T = (\S+)$", out, re.MULTILINE
        )
    }
    judged = {
        m.group(1): m.groups()[1:]
        for m in re.finditer(
            r"^(tuned|start): objective = (\S+) dB, flat = (\S+) dB vs passive, "
            r"u_max = (\S+), speed_error_rms = (\S+) m/s$", out, re.MULTILINE,
        )
    }  # fmt: skip
    assert set(found) == set(judged) == {"tuned", "start"}, out
    assert [float(x) for x in found["start"]] == [ALPHA, BETA, T]
    alpha, beta, tau = (float(x) for x in found["tuned"])
    assert 20.0 <= beta <= 300.0 and 0.0 <= alpha <= 200.0 and 0.01 <= tau <= 1.0
    assert float(judged["tuned"][0]) <= float(judged["start"][0])
    assert "judged on 9 seeds" in out
    # Each printed judgement, re-derived from single runs of the flat scenario (the suite
    # rig as it is, shortened as the example says) on seeds k = 0..8 (sensors 1000 + k,
    # plate 2000 + k), against the passive input of the same runs: the median dB, the
    # worst u_max and speed error, and J = median dB + the penalties of
    # scanvib.tuning.suite_objective (10 dB per dB over passive + 1 dB, per limit cycle,
    # per 100 % of median speed error over 2 % of V_d). The rig is suite_base() here: an
    # example rig that drifted from the suite's would not reproduce these numbers.
    rig = suite_base().with_values("simulation", duration=1.5, window_start=0.5)
    runs = [rig.with_values("sensors", seed=1000 + k).with_values("surface", seed=2000 + k)
            for k in range(9)]  # fmt: skip
    passive_runs = [c.with_values("controller", kind="passive", passive_input=None) for c in runs]
    passive = [compute_metrics(simulate(c))["vib_rms"] for c in passive_runs]
    for name in ("tuned", "start"):
        a, b, t = (float(x) for x in found[name])
        m = [compute_metrics(simulate(c.with_values("controller", alpha=a, beta=b, T=t)))
             for c in runs]  # fmt: skip
        db = [20 * math.log10(x["vib_rms"] / p) for x, p in zip(m, passive, strict=True)]
        speed = [x["speed_error_rms"] for x in m]
        cycles = float(np.mean([float(x["limit_cycle"]) > 0.5 for x in m]))
        over_speed = float(np.median(speed)) / (0.02 * rig.reference.speed) - 1.0
        j = float(np.median(db)) + 10 * (max(0.0, max(db) - 1.0) + cycles + max(0.0, over_speed))
        objective, flat, u_max, worst_speed = (float(x) for x in judged[name])
        assert flat == pytest.approx(float(np.median(db)), rel=1e-9, abs=1e-9), name
        assert objective == pytest.approx(j, rel=1e-9, abs=1e-9), name
        assert u_max == pytest.approx(max(x["u_max"] for x in m), rel=1e-5) and u_max <= 0.3
        assert worst_speed == pytest.approx(max(speed), rel=1e-11), name
    assert not any(workdir.iterdir())


def test_identify_rig(workdir: Path, tmp_path: Path) -> None:
    out = run_example("identify_rig.py", str(tmp_path), cwd=workdir)
    truth = {"bt_mt": 0.8, "ct_mt": 0.6, "ks_ms": 4000.0, "cs_ms": 3.0, "d": 0.5}
    tolerance = {"bt_mt": 0.05, "ct_mt": 0.05, "ks_ms": 0.02, "cs_ms": 0.15, "d": 0.2}
    found = {}
    for line in out.splitlines():
        parts = line.split()
        if parts and parts[0] in truth:
            found[parts[0]] = float(parts[1])
            assert float(parts[3]) == truth[parts[0]]
    assert set(found) == set(truth)
    for name, value in found.items():
        assert value == pytest.approx(truth[name], rel=tolerance[name]), name
    # The paper's design on the identified plant: Eq. (17)'s steady-state error with the
    # rig's true c_t/m_t, and the same vibration as on the true plant.
    pattern = r"on the (\w+) plant: vib_rms = (\S+) m/s², speed_error_final = (\S+) m/s"
    runs = {k: (float(a), float(b)) for k, a, b in re.findall(pattern, out)}
    assert set(runs) == {"identified", "truth"}
    assert runs["identified"][1] == pytest.approx(steady_speed_error(BETA, 0.6), rel=0.02)
    assert runs["identified"][0] == pytest.approx(runs["truth"][0], rel=0.2)
    assert {p.name for p in tmp_path.iterdir()} >= {"plan.csv", "rig.csv"}
    assert not any(workdir.iterdir())


def test_export_c(workdir: Path, tmp_path: Path) -> None:
    folder = tmp_path / "ctrl"
    out = run_example("export_c.py", str(folder), cwd=workdir)
    names = {"scanvib_ctrl.h", "scanvib_ctrl.c", "test_vectors.c", "vectors.csv", "README.md"}
    listed = {line.split()[0] for line in out.splitlines() if line.strip()}
    assert names <= listed
    for name in names:
        assert (folder / name).is_file() and (folder / name).stat().st_size > 0
    assert not any(workdir.iterdir())
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler to build the exported controller")
    subprocess.run(
        [cc, "-std=c99", "-O2", "-o", "test_vectors", "test_vectors.c", "scanvib_ctrl.c", "-lm"],
        cwd=folder, check=True, capture_output=True, timeout=120,
    )  # fmt: skip
    proc = subprocess.run(["./test_vectors", "vectors.csv"], cwd=folder, capture_output=True,
                          text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 0 and proc.stdout.startswith("PASS"), proc.stdout + proc.stderr

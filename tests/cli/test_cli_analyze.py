"""The ``scanvib analyze`` command: outputs, and one-line errors for bad input."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from scanvib.cli import main

SMALL_GRIDS = [
    "--alpha-grid",
    "0:600:4",
    "--T-grid",
    "0.01:0.3:3:log",
    "--beta-grid",
    "5:500:3:log",
]
SCRIPT = Path(sys.executable).with_name("scanvib")


def test_json_has_the_required_keys_and_the_paper_numbers(tmp_path: Path, capsys) -> None:
    out = tmp_path / "a.json"
    assert main(["analyze", "--preset", "paper", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    for key in (
        "stable",
        "closed_loop_poles",
        "dominant_pole",
        "gs_coefficients",
        "gs_stable",
        "theorem1",
        "margins",
        "parameters",
    ):
        assert key in data
    assert data["stable"] is True and data["gs_stable"] is True
    poles = data["closed_loop_poles"]
    assert len(poles) == 6 and all(len(p) == 2 for p in poles)
    assert max(p[0] for p in poles) == pytest.approx(data["dominant_pole"]["re"])
    # A1 = (k_s/m_s)/T² and A4 = c_s/m_s + α + 2/T for Table 2 with α = 60, T = 0.1.
    assert data["gs_coefficients"]["A1"] == pytest.approx(2518.0 / 0.01)
    assert data["gs_coefficients"]["A4"] == pytest.approx(1.88 + 60.0 + 20.0)
    t1 = data["theorem1"]
    assert t1["holds"] is False and t1["minimal_beta"] is None
    assert len(t1["conditions"]) == 2 and all("value" in c for c in t1["conditions"].values())
    assert data["margins"]["phase_margin_deg"] > 0
    assert data["margins"]["gain_margin"] is None  # infinite → null in JSON
    assert "stable: True" in capsys.readouterr().out


def test_without_files_the_json_goes_to_stdout(capsys) -> None:
    assert main(["analyze", "--controller", "passive"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["margins"] is None
    got = sorted(complex(*p).imag for p in data["closed_loop_poles"])
    w = math.sqrt(2518.0 - 0.94**2)
    assert got == pytest.approx([-w, 0.0, w])


@pytest.mark.parametrize(
    "bad",
    [
        ["--T", "0"],
        ["--T", "-0.1"],
        ["--alpha", "nan"],
        ["--T-grid", "0.1:0.01:3"],
        ["--T-grid=-0.1:1:3"],
        ["--T-grid", "0:1:3"],
        ["--alpha-grid", "0:100:0"],
        ["--alpha-grid", "100:0:3"],
        ["--beta-grid", "nan:10:3"],
        ["--beta-grid", "1:2"],
        ["--beta-range", "10:1"],
        ["--beta-range", "nan:1"],
        ["--q-z", "1,2"],
        ["--q-beta", "-1"],
        ["--set", "controller.T=0"],
    ],
)
def test_bad_input_is_one_line_exit_2_and_writes_nothing(bad, tmp_path: Path, capsys) -> None:
    json_path, out = tmp_path / "j" / "a.json", tmp_path / "out"
    code = main(["analyze", *bad, "--json", str(json_path), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("scanvib: error: ")
    assert "Traceback" not in err
    assert not json_path.parent.exists() and not out.exists()


def test_unwritable_output_fails_before_computing(tmp_path: Path, capsys) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code = main(["analyze", "--json", str(blocker / "a.json")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "not writable" in err


def test_console_script_writes_every_output(tmp_path: Path) -> None:
    json_path, out = tmp_path / "analysis.json", tmp_path / "out"
    cmd = [str(SCRIPT), "analyze", "--preset", "paper", "--json", str(json_path), "--out", str(out)]
    proc = subprocess.run(cmd + SMALL_GRIDS, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    names = [
        "stability_map_alpha_T.png",
        "stability_map_alpha_beta.png",
        "estimator_bode.png",
        "disturbance_bode.png",
        "loop_gain_bode.png",
    ]
    for name in names:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    report = (out / "analysis.md").read_text()
    assert "**stable**" in report and "sufficient, not necessary" in report
    data = json.loads(json_path.read_text())
    maps = data["stability_maps"]
    assert [m["x"]["name"] + "," + m["y"]["name"] for m in maps] == ["alpha,T", "alpha,beta"]
    assert len(maps[0]["max_real_part"]) == 3 and len(maps[0]["max_real_part"][0]) == 4


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (["--T", "1e-200"], "controller.T = 1e-200"),
        (["--T", "1e200"], "controller.T = 1e+200"),
        (["--set", "plant.ks_ms=1e300"], "plant.ks_ms = 1e+300"),
    ],
)
def test_values_beyond_floating_point_are_one_line(
    capsys: pytest.CaptureFixture[str], args: list[str], field: str
) -> None:
    """They used to overflow inside the analysis (an internal error); now the field is named."""
    code = main(["analyze", *args])
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and err.count("\n") == 1
    assert err.startswith(f"scanvib: error: {field} is out of range") and "[1e-09, 1e+09]" in err

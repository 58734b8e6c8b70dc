"""The command line: outputs, sidecars and every bad input of issue 2."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from cli_run import run
from scanvib.config.params import PRESETS
from scanvib.model.loop import COLUMNS

HEADER = "t,drive_pos,drive_vel,drive_acc,rel_pos,rel_vel,rel_acc,u,ref_vel,ref_acc,err_vel,err_acc"


def test_each_command_help_states_its_real_default_preset(
    capsys: pytest.CaptureFixture[str],
) -> None:
    # The commands of Section 5, the Monte Carlo, the C export and the suite's design
    # commands (tune, design: the suite's base rig, like compare) describe the MEMS rig.
    mems = {"experiment", "robustness", "export-c", "tune", "design"}
    for name in ("config", "simulate", "analyze", "replay", *sorted(mems)):
        code, out, _ = run(capsys, name, "--help")
        expected = "mems" if name in mems else "paper"
        assert code == 0 and f"named preset (default: {expected})" in " ".join(out.split()), name
    # Without --preset, config prints the paper's continuous controller (f_s = 0), not mems' 1 kHz.
    assert tomllib.loads(run(capsys, "config")[1])["controller"]["sample_rate"] == 0.0


def test_config_prints_the_full_toml(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "config", "--preset", "paper", "--beta", "10")
    assert code == 0
    data = tomllib.loads(out)
    assert data["controller"]["beta"] == 10.0 and data["plant"]["ks_ms"] == 2518.0


def test_simulate_writes_csv_sidecar_and_prints_metrics(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    target = tmp_path / "sub" / "run.csv"
    code, out, err = run(
        capsys, "simulate", "--controller", "passive", "--duration", "1", "--set",
        "simulation.window_start=0.5", "--out", str(target),
    )  # fmt: skip
    assert code == 0, err
    metrics = json.loads(out)
    lines = target.read_text().splitlines()
    assert lines[0] == HEADER == ",".join(COLUMNS)
    assert len(lines) == 1 + 10001  # 1 s at the default 0.1 ms step, both ends
    rows = list(csv.DictReader(lines))
    # The passive input is velocity-matched: (c_t/b_t) V_d = 0.05.
    assert float(rows[-1]["u"]) == pytest.approx(0.05)
    sidecar = json.loads((tmp_path / "sub" / "run.json").read_text())
    assert sidecar["scanvib_version"]
    assert sidecar["parameters"]["controller"]["kind"] == "passive"
    assert sidecar["metrics"] == metrics
    assert not [p for p in target.parent.iterdir() if p.name.startswith(".")]


def test_feedforward_and_literal_passive_flags(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "config", "--feedforward")
    data = tomllib.loads(out)
    assert code == 0 and data["controller"]["feedforward"] is True
    code, out, _ = run(capsys, "config", "--controller", "passive", "--passive-input", "29.2")
    data = tomllib.loads(out)
    assert code == 0 and data["controller"]["passive_input"] == 29.2
    # Each flag only counts for its own controller kind; the other is refused, not ignored.
    code, _, err = run(capsys, "config", "--feedforward", "--passive-input", "29.2")
    assert code == 2 and "controller.passive_input = 29.2 has no effect" in err


@pytest.mark.parametrize(
    ("args", "text"),
    [
        (["--T", "0"], "controller.T = 0.0 is out of range"),
        (["--T", "-0.1"], "controller.T"),
        (["--beta", "0"], "controller.beta = 0.0 is out of range"),
        (["--beta", "-5"], "controller.beta"),
        (["--omega", "0"], "reference.omega = 0.0 is out of range"),
        (["--beta", "nan"], "controller.beta = nan"),
        (["--set", "plant.ks_ms=nan"], "plant.ks_ms = nan"),
        (["--alpha", "sixty"], "controller.alpha = 'sixty' is not a number"),
        (["--set", "controller.beta=fast"], "controller.beta = 'fast' is not a number"),
        (["--preset", "nope"], "unknown preset 'nope'"),
        (["--set", "plant.mass=1"], "unknown key plant.mass"),
        (["--set", "motor.gain=1"], "unknown section [motor]"),
        (["--dt", "5", "--duration", "3"], "simulation.dt = 5.0 is out of range"),
        (["--solver", "euler"], "simulation.solver = 'euler' is invalid"),
        (["--controller", "pid"], "controller.kind = 'pid' is invalid"),
    ],
)
def test_bad_parameters_give_one_line_and_status_2(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, args: list[str], text: str
) -> None:
    target = tmp_path / "run.csv"
    code, out, err = run(capsys, "simulate", *args, "--out", str(target))
    assert code == 2
    assert err.count("\n") == 1 and text in err and "Traceback" not in err
    assert "allowed" in err or "not a number" in err
    assert out == "" and not target.exists() and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("content", "text"),
    [
        ("[plant\nks_ms = 1\n", "malformed TOML"),
        ("[plant]\nks_ms = \n", "malformed TOML"),
        ("[plant]\nmass = 1.0\n", "unknown key plant.mass"),
        ("[motor]\ngain = 1.0\n", "unknown section [motor]"),
        ("[controller]\nT = -1.0\n", "controller.T = -1.0"),
        ("plant = 3\n", "[plant] must be a table"),
    ],
)
def test_bad_config_files(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, content: str, text: str
) -> None:
    config = tmp_path / "c.toml"
    config.write_text(content)
    target = tmp_path / "out" / "run.csv"
    code, _, err = run(capsys, "simulate", "--config", str(config), "--out", str(target))
    assert code == 2 and err.count("\n") == 1 and text in err
    assert not (tmp_path / "out").exists()


def test_unwritable_outputs(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    blocker = tmp_path / "file.txt"
    blocker.write_text("not a folder")
    code, _, err = run(capsys, "simulate", "--out", str(blocker / "run.csv"))
    assert code == 2 and err.count("\n") == 1 and "not writable" in err
    code, _, err = run(capsys, "paper", "--out", str(blocker / "paper"))
    assert code == 2 and err.count("\n") == 1 and "not writable" in err
    code, _, err = run(capsys, "simulate", "--out", str(tmp_path))
    assert code == 2 and "is a folder" in err
    assert blocker.read_text() == "not a folder"


def test_divergence_exits_3_with_the_time(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(
        capsys, "simulate", "--controller", "passive", "--passive-input", "29.2",
        "--set", "simulation.divergence_bound=40",
    )  # fmt: skip
    assert code == 3 and err.count("\n") == 1 and "diverged at t = " in err


def test_usage_errors_are_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, "simulate", "--no-such-flag")
    assert code == 2 and err.count("\n") == 1
    code, _, err = run(capsys, "paper")  # --out is required
    assert code == 2 and err.count("\n") == 1


def test_console_script_paper_end_to_end(tmp_path: Path) -> None:
    """The installed command, in a fresh process, writes the whole study."""
    exe = Path(sys.executable).parent / "scanvib"
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "scanvib"]
    out = tmp_path / "paper"
    proc = subprocess.run(
        [*cmd, "paper", "--out", str(out)], capture_output=True, text=True, timeout=300,
        env={**os.environ, "MPLBACKEND": "Agg"},
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    for name in ("fig4a.png", "fig4b.png", "fig4c.png", "fig5a.png", "fig5b.png"):
        assert (out / name).stat().st_size > 10_000
    report = (out / "report.md").read_text()
    assert "![" in report and "inconsistencies" in report and "| NO |" not in report
    rows = list(csv.DictReader((out / "metrics.csv").read_text().splitlines()))
    assert {r["run"] for r in rows} >= {"beta_5", "beta_10", "beta_160", "passive_matched"}
    params = json.loads((out / "params.json").read_text())
    assert params["scanvib_version"] and params["runs"]["beta_5"]["controller"]["beta"] == 5.0
    bad = subprocess.run(
        [*cmd, "simulate", "--beta", "-1"], capture_output=True, text=True, timeout=120
    )
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "Traceback" not in bad.stderr


#: Golden runs of Section 4 from the reference solver (tests/data/README.md).
GOLDEN = Path(__file__).parents[1] / "data"


def _at_golden(line: Line2D, name: str, column: str) -> tuple[np.ndarray, np.ndarray, float]:
    """A figure line's y at the golden file's times, the golden column and its peak."""
    golden = np.genfromtxt(GOLDEN / name, delimiter=",", names=True)
    x, y = np.asarray(line.get_xdata()), np.asarray(line.get_ydata())
    index = np.searchsorted(x, golden["t"] - 1e-9)
    np.testing.assert_allclose(x[index], golden["t"], rtol=0, atol=1e-12)
    return y[index], golden[column], float(np.max(np.abs(golden[column])))


def test_paper_figures_show_the_runs_of_section_4(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """What ``scanvib paper`` draws: the golden runs of the reference solver (to the
    simulator's accuracy target, tests/test_golden.py), Eq. (10)'s v_td and the passive
    drive of Eq. (1), solved by hand."""
    saved: list[Figure] = []
    original = Figure.savefig

    def capture(fig: Figure, *args: object, **kwargs: object) -> None:
        saved.append(fig)
        original(fig, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", capture)
    code, _, err = run(capsys, "paper", "--out", str(tmp_path / "paper"))
    assert code == 0, err
    titles = [f.axes[0].get_title() for f in saved]
    heads = ("Fig. 4(a)", "Fig. 4(b)", "Fig. 4(c)", "Fig. 5(a)", "Fig. 5(b)", "Beyond the paper")
    assert len(saved) == 6 and all(t.startswith(h) for t, h in zip(titles, heads, strict=True))
    assert all(len(f.axes) == 1 for f in saved)
    fig4a, fig4b, fig4c, fig5a, fig5b, long = (f.axes[0].get_lines() for f in saved)
    assert [ln.get_label() for ln in fig4a] == ["β = 5", "β = 10", "β = 160"]
    assert [ln.get_label() for ln in fig4b] == ["β = 5", "β = 10", "β = 160"]
    for line in (*fig4a, *fig4b, *fig4c, *fig5a, *fig5b):
        x = line.get_xdata()
        assert x.size == 30001 and x[0] == 0.0 and x[-1] == pytest.approx(3.0)  # 0.1 ms
    # Fig. 4(a), 4(c), 5(b): the golden runs of β = 5 and 160 and the passive run.
    for line, name in ((fig4a[0], "paper_beta5.csv"), (fig4a[2], "paper_beta160.csv")):
        shown, golden, peak = _at_golden(line, name, "err_vel")
        assert np.max(np.abs(shown - golden)) <= 1e-4 * peak
    speeds = (
        (fig4c[0], "paper_beta5.csv"),
        (fig4c[2], "paper_beta160.csv"),
        (fig5a[0], "paper_beta160.csv"),
        (fig5a[1], "paper_passive.csv"),
    )
    for line, name in speeds:
        shown, golden, peak = _at_golden(line, name, "drive_vel")
        assert np.max(np.abs(shown - golden)) <= 1e-4 * peak
    for line, name in ((fig5b[0], "paper_beta160.csv"), (fig5b[1], "paper_passive.csv")):
        shown, golden, peak = _at_golden(line, name, "rel_pos")
        assert np.max(np.abs(shown - 1e3 * golden)) <= 1e-5 * 1e3 * peak  # drawn in mm
    # v_td of Eq. (10) with ξ = 1: V_d (1 − (1 + ωt) e^{−ωt}); the passive drive of Eq. (1)
    # under u = (c_t/b_t) V_d: V_d (1 − e^{−(c_t/m_t) t}) (Table 2).
    paper = PRESETS["paper"]
    v_d, w, c = paper.reference.speed, paper.reference.omega, paper.plant.ct_mt
    for line in (fig4c[3], fig5a[2]):
        t = line.get_xdata()
        assert line.get_label() == "$v_{td}$"
        v_td = v_d * (1 - (1 + w * t) * np.exp(-w * t))
        np.testing.assert_allclose(line.get_ydata(), v_td, rtol=0, atol=1e-12)
    t = fig5a[1].get_xdata()
    np.testing.assert_allclose(fig5a[1].get_ydata(), -v_d * np.expm1(-c * t), rtol=0, atol=1e-12)
    # Beyond the paper: |x̃̈_s| over 60 s on a log axis (every 10th 0.1 ms step).
    assert saved[5].axes[0].get_yscale() == "log"
    x, y = long[0].get_xdata(), long[0].get_ydata()
    assert x.size == 60001 and x[-1] == pytest.approx(60.0) and np.all(y > 0.0)


def test_outputs_get_the_usual_file_mode(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    mask = os.umask(0)
    os.umask(mask)
    target = tmp_path / "run.csv"
    code, _, _ = run(capsys, "simulate", "--duration", "1.5", "--out", str(target))
    assert code == 0
    assert (target.stat().st_mode & 0o777) == (0o666 & ~mask)


def test_an_internal_error_is_one_line_with_status_70(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A bug is reported in one line (no traceback) unless SCANVIB_DEBUG asks for it."""
    from scanvib.cli import runs

    def broken(args: object) -> int:
        raise TypeError("unexpected")

    monkeypatch.setattr(runs, "cmd_config", broken)
    monkeypatch.delenv("SCANVIB_DEBUG", raising=False)
    code, _, err = run(capsys, "config")
    assert code == 70 and err == (
        "scanvib: internal error: TypeError: unexpected (a bug in scanvib; "
        "SCANVIB_DEBUG=1 shows the traceback)\n"
    )
    monkeypatch.setenv("SCANVIB_DEBUG", "1")
    with pytest.raises(TypeError, match="unexpected"):
        run(capsys, "config")


def test_library_warnings_do_not_reach_the_terminal(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import warnings

    import numpy as np

    from scanvib.cli import runs

    def noisy(args: object) -> int:
        warnings.warn("raw library warning", RuntimeWarning, stacklevel=1)
        np.log(np.zeros(1))  # a NumPy divide-by-zero warning
        return 0

    monkeypatch.setattr(runs, "cmd_config", noisy)
    code, out, err = run(capsys, "config")
    assert code == 0 and out == "" and err == ""


def test_a_closed_pipe_ends_quietly(tmp_path: Path) -> None:
    """Output into a pipe whose reader has gone (`scanvib config | head`): 141, no stderr."""
    exe = Path(sys.executable).parent / "scanvib"
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "scanvib"]
    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader is gone before the first write
    try:
        proc = subprocess.run([*cmd, "config"], stdout=write_end, stderr=subprocess.PIPE,
                              timeout=120, check=False)  # fmt: skip
    finally:
        os.close(write_end)
    assert proc.returncode == 141 and proc.stderr == b""

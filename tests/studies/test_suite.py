"""The long-scan suite (issue 14, point 1): shipped files, rules, user folders, CLI.

The rules come from the issue's text (≥ 30 s, 1 kHz with the causal hold, the
``mems`` sensors, |u| ≤ 0.3, scored from 1 s), not from the suite's own constants.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path

import pytest

from cli_run import run
from scanvib.config.params import PRESETS
from scanvib.rig.scan import job_duration
from scanvib.studies.compare import METHODS, run_compare
from scanvib.suite import (
    build_scenario,
    load_suite,
    read_scenario,
    read_scenarios,
    shipped_folder,
    suite_base,
)

#: The issue's seven scenarios, in the suite's order.
NAMES = ("flat", "rough", "seams", "mode_-20", "mode_+20", "coulomb", "raster")
#: A user scenario: a sine plate, no other change.
SINE = '[scenario]\ndescription = "sine plate"\n\n[surface]\nprofile = "sine"\n'
#: Short runs for the CLI.
SHORT = ("--duration", "1.2", "--set", "simulation.window_start=0.4")


def test_every_shipped_file_loads_and_obeys_the_rules() -> None:
    files = sorted(p.stem for p in shipped_folder().glob("*.toml"))
    assert files == sorted(NAMES)
    suite = {s.name: s for s in load_suite()}
    assert list(suite) == list(NAMES)
    mems = PRESETS["mems"]
    for name, s in suite.items():
        c = s.config
        assert c.simulation.duration >= 30.0, name
        assert c.controller.sample_rate == 1000.0 and c.controller.delay is False, name
        assert c.sensors == mems.sensors, name  # the mems sensors, seed and all
        assert c.controller.spike_threshold == mems.controller.spike_threshold, name
        assert c.actuator.u_max == 0.3, name
        assert c.simulation.window_start == 1.0, name
        assert s.description and "\n" not in s.description
        # The file says what differs from the base rig, nothing else.
        raw = tomllib.loads((shipped_folder() / f"{name}.toml").read_text())
        assert set(raw) <= {"scenario", "plant", "surface", "scan"}, name


def test_each_scenario_is_what_its_name_says() -> None:
    suite = {s.name: s for s in load_suite()}
    base = suite_base()
    assert suite["flat"].config == base and suite["flat"].nominal == base
    assert suite["rough"].config.surface.profile == "random"
    assert suite["seams"].config.surface.profile == "bumps"
    for name in ("rough", "seams"):  # the plate covers the slow passive run's 1.5 m
        v, t = base.reference.speed, 2 * base.simulation.duration
        assert suite[name].config.surface.length >= v / 2 * t
    for name, factor in (("mode_-20", 0.8), ("mode_+20", 1.2)):
        s = suite[name]
        assert s.config.plant.ks_ms == pytest.approx(base.plant.ks_ms * factor**2, rel=1e-15)
        assert s.nominal == base  # designs on the model
    coulomb = suite["coulomb"].config.plant
    assert coulomb.friction == "coulomb" and coulomb.stick_velocity > 0
    raster = suite["raster"]
    assert raster.config.scan.pattern == "raster" and raster.config.scan.lines == 5
    assert raster.distance is None
    # Each line: forward pass, dwell, return at V_d, dwell (Table 2's V_d, 50 mm passes).
    scan, v = raster.config.scan, base.reference.speed
    job = 5 * (2 * scan.line_length / v + 2 * scan.dwell)
    assert job_duration(raster.config) == pytest.approx(job)
    assert raster.config.simulation.duration == max(30.0, job + min(5 / base.plant.ct_mt, 20.0))
    for name in NAMES[:-1]:
        assert suite[name].distance == pytest.approx(base.reference.speed * 30.0 / 2)


def test_list_prints_every_scenario_and_exits_0(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "compare", "--list")
    assert code == 0 and err == ""
    lines = out.splitlines()
    assert [line.split()[0] for line in lines] == list(NAMES)
    for line, s in zip(lines, load_suite(), strict=True):
        assert f"{s.config.simulation.duration:g} s" in line and s.description in line


def test_a_user_folder_adds_a_scenario_that_runs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "sine.toml").write_text(SINE, encoding="utf-8")
    code, out, _ = run(capsys, "compare", "--list", "--scenarios", str(mine))
    assert code == 0 and out.splitlines()[-1].split()[0] == "sine"
    assert [s.name for s in read_scenarios(mine)] == [*NAMES, "sine"]
    dest = tmp_path / "out"
    flags = ("--scenarios", str(mine), "--scenario", "sine", "--method", "paper",
             "--method", "passive")  # fmt: skip
    code, out, err = run(capsys, "compare", *SHORT, *flags, "--out", str(dest))
    assert code == 0, err
    assert out.startswith("sine: recommended ")
    rows = (dest / "comparison.csv").read_text().splitlines()
    assert [r.split(",")[:3] for r in rows[1:]] == [["sine", m, "ok"] for m in ("paper", "passive")]


@pytest.mark.parametrize(
    ("name", "text", "named"),
    [
        ("bad.toml", "[scenario\ndescription = 'x'\n", "malformed TOML"),
        ("bad.toml", "[surface]\nprofile = 'sine'\n", "[scenario] table is missing"),
        ("bad.toml", "[scenario]\ndescription = 'x'\nspeed = 1\n", "unknown key scenario.speed"),
        ("bad.toml", "[scenario]\ndescription = 'x'\n[plant]\nmass = 1\n",
         "unknown key plant.mass"),
        ("bad.toml", "[scenario]\ndescription = 'x'\n[plant]\nks_ms = -5\n",
         "plant.ks_ms = -5"),
        ("bad.toml", "[scenario]\ndescription = 'x'\nmode_error = 3\n",
         "scenario.mode_error = 3 is out of range; allowed: -0.5 to 1"),
        ("bad.toml", "[scenario]\ndescription = 3\n", "scenario.description = 3"),
        ("flat.toml", SINE, "'flat' is a shipped scenario"),
        ("a b.toml", SINE, "name 'a b' is invalid"),
    ],
)  # fmt: skip
def test_a_bad_user_file_is_one_line_exit_2_and_nothing_written(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str, text: str, named: str
) -> None:
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "good.toml").write_text(SINE, encoding="utf-8")
    (mine / name).write_text(text, encoding="utf-8")
    out = tmp_path / "out"
    code, stdout, err = run(capsys, "compare", *SHORT, "--scenarios", str(mine), "--out", str(out))
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("scanvib: error: scenario file ")
    assert name in err and named in err, err
    assert stdout == "" and not out.exists()


@pytest.mark.parametrize("make", ["missing", "empty"])
def test_a_folder_without_scenarios_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], make: str
) -> None:
    folder = tmp_path / "mine"
    if make == "empty":
        folder.mkdir()
    code, stdout, err = run(capsys, "compare", "--list", "--scenarios", str(folder))
    assert code == 2 and err.count("\n") == 1 and "--scenarios" in err and stdout == ""


def test_short_variants_of_two_scenarios_give_finite_metrics_for_every_method() -> None:
    base = suite_base().with_values("simulation", duration=1.5, window_start=0.5)
    rough, raster = (read_scenario(shipped_folder() / f"{n}.toml") for n in ("rough", "raster"))
    short = dataclasses.replace(raster, overrides={"scan": {"pattern": "raster", "lines": 1,
                                                            "line_length": 0.01}})  # fmt: skip
    chosen = [build_scenario(rough, base), build_scenario(short, base)]
    assert chosen[1].config.simulation.duration < 30.0  # the test's own short job
    cmp = run_compare(base, only=["rough"], progress=False)
    outcomes = cmp.outcomes["rough"]
    assert list(outcomes) == list(METHODS)
    from scanvib.studies.compare import build_cell, run_cells

    done = run_cells([build_cell(chosen[1], m) for m in METHODS], threads=2)
    for o in [*outcomes.values(), *done]:
        assert o.ok, (o.cell.scenario.name, o.cell.method, o.status)
        for key in ("vib_rms", "vib_peak", "speed_error_max", "u_max", "vib_rms_end"):
            assert math.isfinite(o.metrics[key]), (o.cell.scenario.name, o.cell.method, key)
        assert o.metrics["u_max"] <= 0.3 * (1 + 1e-12)  # |u| within the suite's limit
        # Scored from the window start: the runs were not 30 s ones.
        assert o.result.config.simulation.duration < 30.0


def test_a_nominal_table_gives_the_design_model(tmp_path: Path) -> None:
    text = (
        '[scenario]\ndescription = "dead zone 0.5 on the plant, 0.9 in the model"\n'
        "mode_error = 0.1\n[scenario.nominal]\nplant = { d = 0.9 }\n\n[plant]\nd = 0.5\n"
    )
    (tmp_path / "dz.toml").write_text(text, encoding="utf-8")
    s = next(s for s in load_suite(folder=tmp_path) if s.name == "dz")
    base = suite_base()
    assert (s.config.plant.d, s.nominal.plant.d) == (0.5, 0.9)
    assert s.config.plant.ks_ms == pytest.approx(base.plant.ks_ms * 1.1**2, rel=1e-15)
    assert s.nominal.plant.ks_ms == base.plant.ks_ms


def test_compare_without_out_or_list_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    code, stdout, err = run(capsys, "compare")
    assert code == 2 and err.count("\n") == 1 and "--out" in err and stdout == ""

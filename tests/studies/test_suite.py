"""The long-scan suite (issue 14, point 1): shipped files, rules, user folders, CLI.

The rules come from the issue's text (≥ 30 s, 1 kHz with the causal hold, the
``mems`` sensors, |u| ≤ 0.3, scored from 1 s), not from the suite's own constants.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
import socket
import time
import tomllib
from pathlib import Path

import pytest

from cli_run import run
from scanvib.config.params import PRESETS
from scanvib.errors import ConfigError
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


# --- issue 23: special entries, structure limits, content and control characters -------------


def _special(folder: Path, kind: str) -> Path:
    path = folder / "odd.toml"
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "folder":
        path.mkdir()
    elif kind == "socket":
        server = socket.socket(socket.AF_UNIX)
        server.bind(str(path))
        server.close()  # the socket file stays
    else:
        path.symlink_to(folder / "nowhere.toml")
    return path


@pytest.mark.parametrize(
    ("kind", "problem"),
    [("fifo", "is a FIFO (named pipe)"), ("folder", "is a folder"), ("socket", "is a socket"),
     ("dangling", "cannot be read: No such file or directory")],
)  # fmt: skip
@pytest.mark.parametrize("listing", [True, False])
def test_a_special_entry_of_a_scenario_folder_is_refused_unopened(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    kind: str,
    problem: str,
    listing: bool,
) -> None:
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "a_good.toml").write_text(SINE, encoding="utf-8")  # sorted before the odd one
    odd = _special(mine, kind)
    real_open = os.open
    opened: list[str] = []

    def spy(path: object, *args: object, **kw: object) -> int:
        opened.append(os.fspath(path))  # type: ignore[arg-type]
        return real_open(path, *args, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(os, "open", spy)
    out = tmp_path / "out"
    argv = ("--list",) if listing else (*SHORT, "--out", str(out))
    start = time.perf_counter()
    code, stdout, err = run(capsys, "compare", *argv, "--scenarios", str(mine))
    assert time.perf_counter() - start < 30  # a FIFO never blocks
    assert code == 2 and stdout == "" and not out.exists()
    assert err == f"scanvib: error: scenario file {str(odd)!r} {problem}" + (
        "; allowed: a regular file (every *.toml of the folder is read)\n"
        if kind != "dangling"
        else "\n"
    )
    assert not any(p.startswith(str(mine)) for p in opened)  # not even the good file


def test_other_entries_of_a_scenario_folder_are_not_looked_at(tmp_path: Path) -> None:
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "sine.toml").write_text(SINE, encoding="utf-8")
    os.mkfifo(mine / "notes.fifo")
    (mine / "sub").mkdir()
    (mine / "link.toml").symlink_to(mine / "sine.toml")  # a link to a file is a file
    assert [s.name for s in read_scenarios(mine)][-2:] == ["link", "sine"]


@pytest.mark.parametrize(
    ("body", "problem"),
    [
        ("[plant]\nks_ms = " + "[" * 3000 + "]" * 3000, "nests values more than 32 deep"),
        ("[sensors]\nseed = " + "9" * 5000, "holds an integer of more than 20 digits"),
        ("[sensors]\nseed = " + "9" * 21, "holds an integer of 21 digits"),
    ],
)
def test_deep_nesting_and_long_integers_in_a_scenario_are_one_refusal(
    tmp_path: Path, body: str, problem: str
) -> None:
    path = tmp_path / "deep.toml"
    path.write_text(SINE + body + "\n", encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        read_scenario(path)
    assert str(info.value) == (
        f"scenario file {str(path)!r} {problem}; allowed: at most "
        + ("32 levels" if "nests" in problem else "20 digits")
    )


def test_a_surface_file_that_is_not_a_plate_is_refused_without_its_content(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    secret = tmp_path / "shadow"
    secret.write_text("root:$6$Kq3secret:19000:0:99999:7:::\ndaemon:*:1:\n", encoding="utf-8")
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "leak.toml").write_text(
        f'[scenario]\ndescription = "x"\n[surface]\nprofile = "file"\nfile = "{secret}"\n',
        encoding="utf-8",
    )
    code, stdout, err = run(capsys, "compare", *SHORT, "--scenarios", str(mine), "--scenario",
                            "leak", "--out", str(tmp_path / "out"))  # fmt: skip
    assert code == 2 and err.count("\n") == 1 and stdout == "", err
    assert f"surface file {str(secret)!r} has no column x or h" in err
    assert "Kq3secret" not in err and "$6$" not in err and "daemon" not in err


def test_control_characters_and_bars_of_a_description_are_escaped_everywhere(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mine = tmp_path / "mine"
    mine.mkdir()
    raw = "weld\x1b[2J seams\r| every\x07 40 mm"
    (mine / "esc.toml").write_text(
        f"[scenario]\ndescription = {json.dumps(raw)}\n", encoding="utf-8"
    )
    (spec,) = [s for s in read_scenarios(mine) if s.name == "esc"]
    assert spec.description == "weld\\x1b[2J seams\\r| every\\x07 40 mm"
    code, out, _ = run(capsys, "compare", "--list", "--scenarios", str(mine))
    assert code == 0 and not any(ch in out for ch in "\x1b\r\x07")
    dest = tmp_path / "out"
    code, _, err = run(capsys, "compare", *SHORT, "--scenarios", str(mine), "--scenario", "esc",
                       "--method", "passive", "--out", str(dest))  # fmt: skip
    assert code == 0, err
    report = (dest / "report.md").read_text(encoding="utf-8")
    assert not any(ch in report for ch in "\x1b\r\x07")
    (row,) = [line for line in report.splitlines() if line.startswith("| esc | weld")]
    cells = re.split(r"(?<!\\)\|", row)[1:-1]  # cells: split on the bars that are not escaped
    header = next(line for line in report.splitlines() if line.startswith("| scenario | descr"))
    assert len(cells) == header.count("|") - 1
    assert cells[1].strip() == "weld\\\\x1b[2J seams\\\\r\\| every\\\\x07 40 mm"

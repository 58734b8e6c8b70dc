"""The buttons: export C is ``scanvib export-c``'s folder; compare runs on the page's design."""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import pytest

from scanvib.cli import main
from scanvib.config.sources import to_toml
from scanvib.errors import ParameterError
from scanvib.ui.actions import EXPORT_FOLDER, compare_base, compare_table, export_zip
from scanvib.ui.state import Choice, compose, design_toml, rig_from_preset


@pytest.fixture(scope="module")
def rig():
    return rig_from_preset("mems")


def test_export_zip_is_the_export_c_folder(rig, tmp_path: Path, capsys) -> None:
    done = compose(rig, Choice.of(rig.config)._replace(beta=120.0, duration=3.0))
    archive = zipfile.ZipFile(io.BytesIO(export_zip(done)))
    names = sorted(archive.namelist())
    path = tmp_path / "design.toml"
    path.write_text(design_toml(done), encoding="utf-8")
    assert main(["export-c", "--config", str(path), "--out", str(tmp_path / "c")]) == 0
    capsys.readouterr()
    cli = sorted(f"{EXPORT_FOLDER}/{p.name}" for p in (tmp_path / "c").iterdir())
    assert names == cli
    ours = json.loads(archive.read(f"{EXPORT_FOLDER}/manifest.json"))
    theirs = json.loads((tmp_path / "c" / "manifest.json").read_text(encoding="utf-8"))
    assert ours["design_id"] == theirs["design_id"]
    assert archive.read(f"{EXPORT_FOLDER}/scanvib_ctrl.c").decode() == (
        tmp_path / "c" / "scanvib_ctrl.c"
    ).read_text(encoding="utf-8")


def test_export_refuses_a_compare_method(rig) -> None:
    with pytest.raises(ParameterError, match="export C"):
        export_zip(compose(rig, Choice.of(rig.config)._replace(kind="pi", duration=3.0)))


def test_compare_base_carries_the_design(rig) -> None:
    choice = Choice.of(rig.config)._replace(alpha=30.0, beta=90.0, T=0.2, scenario="seams")
    paper = compose(rig, choice._replace(duration=5.0))
    base = compare_base(paper)
    c = base.controller
    assert (c.kind, c.alpha, c.beta, c.T) == ("paper", 30.0, 90.0, 0.2)
    assert base.simulation.duration == 5.0
    assert base.surface.profile == rig.config.surface.profile  # no scenario in the base
    designed = compose(rig, Choice.of(rig.config)._replace(kind="rig", duration=5.0))
    base = compare_base(designed)
    assert base.controller.kind == "rig" and base.design == designed.config.design


def test_compare_table_is_compare_on_the_design(rig, tmp_path: Path, capsys) -> None:
    done = compose(rig, Choice.of(rig.config)._replace(beta=90.0, duration=3.0))
    seen: list[str] = []
    methods = ["paper", "rig", "pi_ei"]
    table = compare_table(done, progress=seen.append, only=["flat"], methods=methods)
    assert seen == ["flat (3 methods)"]
    path = tmp_path / "base.toml"
    path.write_text(to_toml(compare_base(done)), encoding="utf-8")
    flags = [f"--method={m}" for m in methods]
    assert main(["compare", "--config", str(path), "--scenario", "flat", *flags, "--out",
                 str(tmp_path / "cmp")]) == 0  # fmt: skip
    printed = capsys.readouterr().out
    pick = next(line for line in printed.splitlines() if line.startswith("flat: recommended"))
    assert f"flat: recommended **{pick.split()[2]}**" in table
    report = (tmp_path / "cmp" / "report.md").read_text(encoding="utf-8")
    rows = [line for line in table.splitlines() if line.startswith("| flat |")]
    assert len(rows) == 3 and all(row in report for row in rows)

"""The output-path policy (scanvib.io.files): collisions, protected inputs, leftovers."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from scanvib.errors import OutputError
from scanvib.io import files
from scanvib.io.files import Outputs, prepare_dir, write_text


@pytest.fixture(autouse=True)
def _fresh() -> None:
    files.reset()
    yield
    files.reset()


def test_two_outputs_on_one_file_are_refused(tmp_path: Path) -> None:
    out = Outputs()
    out.file("--out", tmp_path / "a.csv", sidecar=True)
    with pytest.raises(OutputError, match=r"--log .* is the same file as --out"):
        out.file("--log", tmp_path / "sub" / ".." / "a.csv")
    with pytest.raises(OutputError, match="the sidecar of --out"):
        out.file("--log", tmp_path / "a.json")


def test_an_output_through_a_link_to_an_input_is_refused(tmp_path: Path) -> None:
    cfg = tmp_path / "cfg.toml"
    cfg.write_text("[plant]\n")
    (tmp_path / "soft.toml").symlink_to(cfg)
    os.link(cfg, tmp_path / "hard.toml")
    out = Outputs([("--config", cfg)])
    for name in ("cfg.toml", "soft.toml", "hard.toml"):
        with pytest.raises(OutputError, match=r"input --config|one of the inputs"):
            out.file("--out", tmp_path / name)
    with pytest.raises(OutputError, match="input"):  # the sidecar of x.csv is cfg's twin
        Outputs([("--config", tmp_path / "x.json")]).file("--out", tmp_path / "x.csv", sidecar=True)
    assert cfg.read_text() == "[plant]\n"


def test_protected_inputs_are_never_replaced_by_any_write(tmp_path: Path) -> None:
    log = tmp_path / "log.csv"
    log.write_text("t,u\n")
    Outputs([("a log", log)])
    with pytest.raises(OutputError, match="is one of the inputs"):
        write_text(log, "overwritten")
    assert log.read_text() == "t,u\n"


@pytest.mark.parametrize("label", ["--out", "--json"])
def test_empty_paths_are_refused(label: str) -> None:
    with pytest.raises(OutputError, match=f"{label} '' is empty"):
        Outputs().file(label, "")
    with pytest.raises(OutputError, match=f"{label} '' is empty"):
        Outputs().folder(label, "")
    with pytest.raises(OutputError, match="output folder '' is empty"):
        prepare_dir("")


def test_a_name_too_long_is_refused_before_any_work(tmp_path: Path) -> None:
    limit = os.pathconf(tmp_path, "PC_NAME_MAX")
    with pytest.raises(OutputError, match="file name is too long; allowed: at most"):
        Outputs().file("--out", tmp_path / ("x" * (limit - 4) + ".csv"))
    Outputs().file("--out", tmp_path / ("x" * (limit - 18) + ".csv"))  # fits with mkstemp's extra


def test_created_folders_are_removed_only_when_empty(tmp_path: Path) -> None:
    keep = tmp_path / "existing"
    keep.mkdir()
    (keep / "user.txt").write_text("mine")
    prepare_dir(keep / "new" / "deeper")
    prepare_dir(tmp_path / "other")
    (tmp_path / "other" / "finished.csv").write_text("done")
    files.remove_created_dirs()
    assert not (keep / "new").exists()
    assert (keep / "user.txt").read_text() == "mine"
    assert (tmp_path / "other" / "finished.csv").exists()


def test_an_output_folder_claims_its_files(tmp_path: Path) -> None:
    """Inputs and other outputs directly in an output folder are refused; sub-folders are not."""
    rep = tmp_path / "rep"
    rep.mkdir()
    (rep / "log.csv").write_text("t\n")
    (rep / "sub").mkdir()
    (rep / "sub" / "log.csv").write_text("t\n")
    with pytest.raises(OutputError, match=r"the input a log .* lies in the output folder --out"):
        Outputs([("a log", rep / "log.csv")]).folder("--out", rep)
    Outputs([("a log", rep / "sub" / "log.csv")]).folder("--out", rep)
    out = Outputs()
    out.file("--out", rep / "params.toml")
    with pytest.raises(OutputError, match=r"--out .* lies in the output folder --report"):
        out.folder("--report", rep)
    out = Outputs()
    out.folder("--out", rep, companions=[rep / "analysis.json"])
    out.file("--json", rep / "analysis.json")
    with pytest.raises(OutputError, match=r"--json .* lies in the output folder --out"):
        out.file("--json", rep / "analysis.md")

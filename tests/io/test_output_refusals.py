"""The refusals of the output policy (scanvib.io.files.Outputs), word for word.

The house rule: a refusal is one line naming the field (the flag), the value
(the path) and what is allowed. These tests pin each line whole, so a refusal
that names the wrong path, the wrong input or nothing allowed is caught.
"""

from __future__ import annotations

import errno
import os
from collections.abc import Callable
from pathlib import Path

import pytest

from scanvib.errors import OutputError
from scanvib.gateway.reading import read_toml
from scanvib.io import files
from scanvib.io.files import Outputs


@pytest.fixture(autouse=True)
def _fresh() -> None:
    files.reset()
    yield
    files.reset()


def refused(call: Callable[..., object], *args: object, **kw: object) -> str:
    with pytest.raises(OutputError) as info:
        call(*args, **kw)
    return str(info.value)


def real(path: Path) -> str:
    return os.path.realpath(path)


def test_an_output_on_an_input_names_the_input_by_its_flag(tmp_path: Path) -> None:
    cfg = tmp_path / "cfg.toml"
    cfg.write_text("[plant]\n")
    read_toml(cfg, what="config file 'cfg.toml'")  # read first, under another name
    out = Outputs([("--config", cfg)])
    assert refused(out.file, "--out", cfg) == (
        f"--out {str(cfg)!r} is the same file as the input --config; "
        "allowed: another file (inputs are never overwritten)"
    )
    other = tmp_path / "plan.csv"
    other.write_text("t\n")
    files.protect(other)  # an input without a name
    assert refused(out.file, "--log", other) == (
        f"--log {str(other)!r} is the same file as one of the inputs; "
        "allowed: another file (inputs are never overwritten)"
    )


def test_a_second_declaration_in_one_command_still_knows_the_inputs_names(tmp_path: Path) -> None:
    log = tmp_path / "log.csv"
    log.write_text("t\n")
    Outputs([("the log", log)])
    assert refused(Outputs().file, "--out", log) == (
        f"--out {str(log)!r} is the same file as the input the log; "
        "allowed: another file (inputs are never overwritten)"
    )


def test_two_outputs_on_one_file_name_both(tmp_path: Path) -> None:
    out = Outputs()
    out.file("--out", tmp_path / "a.csv")
    same = tmp_path / "sub" / ".." / "a.csv"
    assert refused(out.file, "--report", same) == (
        f"--report {str(same)!r} is the same file as --out; allowed: another file"
    )


def test_an_output_in_an_output_folder_is_refused(tmp_path: Path) -> None:
    out = Outputs()
    out.folder("--out", tmp_path / "rep")
    inside = tmp_path / "rep" / "x.md"
    assert refused(out.file, "--json", inside) == (
        f"--json {str(inside)!r} lies in the output folder --out, whose files scanvib writes; "
        "allowed: a path outside that folder"
    )


def test_an_output_named_like_its_own_sidecar_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "run.json"
    assert refused(Outputs().file, "--out", path, sidecar=True) == (
        f"--out {str(path)!r} ends in .json, the name of its own sidecar; "
        f"allowed: another suffix, e.g. {str(tmp_path / 'run.csv')!r}"
    )


def test_an_output_folder_that_is_a_file_or_a_fifo_is_refused(tmp_path: Path) -> None:
    (tmp_path / "afile").write_text("mine")
    os.mkfifo(tmp_path / "pipe")
    assert refused(Outputs().folder, "--out", tmp_path / "afile") == (
        f"--out {str(tmp_path / 'afile')!r} is a file; allowed: a folder"
    )
    assert refused(Outputs().folder, "--out", tmp_path / "pipe") == (
        f"--out {str(tmp_path / 'pipe')!r} is a FIFO (named pipe); allowed: a folder"
    )
    assert (tmp_path / "afile").read_text() == "mine"


def test_an_output_folder_whose_name_is_too_long_is_refused(tmp_path: Path) -> None:
    path = tmp_path / ("x" * (os.pathconf(tmp_path, "PC_NAME_MAX") + 1))
    assert refused(Outputs().folder, "--out", path) == (
        f"--out {str(path)!r} cannot be written: the file name is too long"
    )


def test_a_reason_without_text_is_the_error_type() -> None:
    assert files._reason(OSError()) == "OSError"
    assert files._reason(PermissionError(errno.EACCES, "Permission denied")) == "Permission denied"
    too_long = OSError(errno.ENAMETOOLONG, "File name too long")
    assert files._reason(too_long) == "the file name is too long"


def test_inputs_and_outputs_in_an_output_folder_are_named(tmp_path: Path) -> None:
    rep = tmp_path / "rep"
    rep.mkdir()
    (rep / "log.csv").write_text("t\n")
    (rep / "plan.csv").write_text("t\n")
    message = refused(Outputs([("a log", rep / "log.csv")]).folder, "--out", rep)
    assert message == (
        f"the input a log {real(rep / 'log.csv')!r} lies in the output folder --out "
        f"{str(rep)!r}, whose files scanvib writes; allowed: a path outside that folder"
    )
    files.reset()
    files.protect(rep / "plan.csv")  # an input without a name
    assert refused(Outputs().folder, "--out", rep) == (
        f"an input {real(rep / 'plan.csv')!r} lies in the output folder --out "
        f"{str(rep)!r}, whose files scanvib writes; allowed: a path outside that folder"
    )
    files.reset()
    out = Outputs()
    out.file("--out", rep / "params.toml")
    assert refused(out.folder, "--report", rep) == (
        f"--out {real(rep / 'params.toml')!r} lies in the output folder --report "
        f"{str(rep)!r}, whose files scanvib writes; allowed: a path outside that folder"
    )


def test_a_folder_claimed_twice_or_as_a_file_is_refused(tmp_path: Path) -> None:
    out = Outputs()
    out.folder("--out", tmp_path / "rep")
    assert refused(out.folder, "--report", tmp_path / "rep") == (
        f"--report {str(tmp_path / 'rep')!r} is also another output; allowed: another"
    )
    out.file("--json", tmp_path / "x")
    assert refused(out.folder, "--figures", tmp_path / "x") == (
        f"--figures {str(tmp_path / 'x')!r} is also another output; allowed: another"
    )


def test_a_folder_made_later_by_the_command_is_removed_after_a_failure(tmp_path: Path) -> None:
    made = tmp_path / "p" / "q"
    assert Outputs().folder("--out", made, create=False) == made
    assert (tmp_path / "p").is_dir() and not made.exists()  # the parent is checked now
    made.mkdir()  # the command makes it, then fails
    files.remove_created_dirs()
    assert not (tmp_path / "p").exists()


def test_an_existing_folder_not_made_by_the_command_is_kept(tmp_path: Path) -> None:
    mine = tmp_path / "mine"
    mine.mkdir()
    Outputs().folder("--out", mine, create=False)
    Outputs().folder("--report", tmp_path / "new", create=True)
    files.remove_created_dirs()
    assert mine.is_dir() and not (tmp_path / "new").exists()


def test_a_relative_folder_made_later_checks_the_current_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    Outputs().folder("--out", "rel", create=False)
    assert not (tmp_path / "rel").exists()
    Path("rel").mkdir()
    files.remove_created_dirs()
    assert not (tmp_path / "rel").exists()

"""What one command read, claimed and created (scanvib.io.scope)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from scanvib.gateway.reading import read_bytes
from scanvib.io import files, scope
from scanvib.io.files import Outputs, write_text


@pytest.fixture(autouse=True)
def _fresh() -> None:
    files.reset()
    yield
    files.reset()


def made(folder: Path, name: str, text: str = "a = 1\n") -> Path:
    path = folder / name
    path.write_text(text)
    return path


def test_a_file_read_during_the_command_is_protected_under_its_name(tmp_path: Path) -> None:
    Outputs()  # the outputs are declared: reads from now on are inputs at once
    late = made(tmp_path, "late.toml")
    read_bytes(late, what="config file 'late.toml'", max_bytes=100)
    assert scope.protected_as(late) == "config file 'late.toml'"
    assert scope.protected_paths() == {os.path.realpath(late): "config file 'late.toml'"}


def test_another_name_of_a_file_read_is_protected_too(tmp_path: Path) -> None:
    cfg = made(tmp_path, "cfg.toml")
    os.link(cfg, tmp_path / "hard.toml")
    read_bytes(cfg, what="config file 'cfg.toml'", max_bytes=100)  # before the outputs
    out = Outputs()
    with pytest.raises(ValueError, match=r"the same file as the input config file 'cfg\.toml'"):
        out.file("--out", tmp_path / "hard.toml")
    assert scope.protected_as(tmp_path / "hard.toml") == "config file 'cfg.toml'"
    assert list(scope.protected_paths()) == [os.path.realpath(cfg)]  # real paths only


def test_an_input_named_or_not_is_found_by_path_and_by_inode(tmp_path: Path) -> None:
    a, b = made(tmp_path, "a.csv"), made(tmp_path, "b.csv")
    scope.protect(a, "the log")
    scope.protect(b)
    os.link(b, tmp_path / "b2.csv")
    assert scope.protected_as(a) == "the log"
    assert scope.protected_as(tmp_path / "b2.csv") == ""  # an input without a name
    assert scope.protected_as(tmp_path / "other.csv") is None
    assert scope.protected_paths() == {os.path.realpath(a): "the log",
                                       os.path.realpath(b): ""}  # fmt: skip
    scope.protect(tmp_path / "missing.csv", "plan")  # no inode: its path only
    assert scope.protected_as(tmp_path / "missing.csv") == "plan"


def test_the_files_remembered_before_the_outputs_are_bounded(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A long-lived process (the page server) that reads many files keeps only the latest."""
    monkeypatch.setattr(scope, "_MAX_READ", 4)
    read = [made(tmp_path, f"f{k}.toml") for k in range(10)]
    for path in read:
        read_bytes(path, what=f"file {path.name}", max_bytes=100)
    assert len(scope._READ) <= 4 + 1  # two keys (path, inode) per file, the oldest dropped
    scope.begin_outputs()
    assert scope.protected_as(read[-1]) == "file f9.toml"
    assert scope.protected_as(read[0]) is None  # forgotten: path and inode


def test_a_created_file_already_gone_is_no_error(tmp_path: Path) -> None:
    path = write_text(tmp_path / "new.csv", "ours")
    os.unlink(path)
    scope.discard_created()
    assert list(tmp_path.iterdir()) == []


def test_created_folders_are_removed_deepest_first(tmp_path: Path) -> None:
    for rel in ("a", "a/b", "a/b/c", "z", "a/y"):
        (tmp_path / rel).mkdir()
    for rel in ("a", "z", "a/b", "a/y", "a/b/c"):  # in an order of their own
        scope.created_dir(tmp_path / rel)
    scope.discard_created()
    assert list(tmp_path.iterdir()) == []

"""Where the writer asks the system (scanvib.io.files): name limits, renames, folder syncs."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import pytest

from scanvib.errors import OutputError, WriteError
from scanvib.io import files
from scanvib.io.files import write_text

#: Characters a temporary name adds to the output's (the module's docstring).
EXTRA = len(".") + len(".") + 7 + len(".") + 8 + len(".tmp")


@pytest.fixture(autouse=True)
def _fresh() -> None:
    files.reset()
    yield
    files.reset()


def fake_pathconf(monkeypatch: pytest.MonkeyPatch, limits: dict[str, int]) -> list[object]:
    """os.pathconf answering NAME_MAX from ``limits`` by folder; OSError for any other folder."""
    asked: list[object] = []

    def pathconf(path: object, name: str) -> int:
        asked.append((os.fspath(path), name))  # type: ignore[arg-type]
        if name != "PC_NAME_MAX":
            raise ValueError(f"unrecognized configuration name {name!r}")
        try:
            return limits[os.path.realpath(os.fspath(path))]  # type: ignore[arg-type]
        except KeyError:
            raise FileNotFoundError(errno.ENOENT, "No such file or directory") from None

    monkeypatch.setattr(files.os, "pathconf", pathconf)
    return asked


def too_long(path: Path) -> str:
    with pytest.raises(OutputError) as info:
        files.check_file_target(path)
    return str(info.value)


def test_the_name_limit_is_the_output_folders_own(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "small").mkdir()
    fake_pathconf(monkeypatch, {str(tmp_path): 255, str(tmp_path / "small"): 60})
    path = tmp_path / "small" / ("x" * (60 - EXTRA + 1))
    assert too_long(path) == (
        f"output file {str(path)!r} cannot be written: the file name is too long; "
        f"allowed: at most {60 - EXTRA} bytes"
    )


def test_a_new_folder_takes_the_limit_of_the_current_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    fake_pathconf(monkeypatch, {str(tmp_path): 50})
    path = tmp_path / "new" / ("x" * (50 - EXTRA + 1))
    assert too_long(path).endswith(f"allowed: at most {50 - EXTRA} bytes")


def test_without_an_answer_the_limit_is_255_bytes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    fake_pathconf(monkeypatch, {})  # the system cannot tell
    path = tmp_path / ("x" * (255 - EXTRA + 1))
    assert too_long(path).endswith(f"allowed: at most {255 - EXTRA} bytes")
    files.check_file_target(tmp_path / ("x" * (255 - EXTRA)))  # fits


def test_a_refused_rename_is_a_write_error_naming_the_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def replace(src: object, dst: object) -> None:
        raise OSError(errno.EIO, "Input/output error")

    monkeypatch.setattr(files.os, "replace", replace)
    path = tmp_path / "run.csv"
    with pytest.raises(WriteError) as info:
        write_text(path, "t\n")
    assert str(info.value) == f"cannot write {str(path)!r}: Input/output error"
    assert list(tmp_path.iterdir()) == []  # the temporary file is gone too


def test_a_folder_that_cannot_be_synced_does_not_fail_the_write(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    real_fsync = os.fsync

    def fsync(fd: int) -> None:
        if os.path.isdir(f"/proc/self/fd/{fd}"):
            raise OSError(errno.EINVAL, "Invalid argument")  # some file systems refuse it
        real_fsync(fd)

    monkeypatch.setattr(files.os, "fsync", fsync)
    path = write_text(tmp_path / "run.csv", "t\n1\n")
    assert path.read_text() == "t\n1\n"


def refusal(path: str | Path) -> str:
    with pytest.raises(OutputError) as info:
        files.check_file_target(path)
    return str(info.value)


def test_an_unusable_name_or_a_folder_is_refused_as_an_output_file(tmp_path: Path) -> None:
    assert refusal("a\0b.csv") == (
        "output file 'a\\x00b.csv' cannot be written: the name holds a NUL byte"
    )
    deep = tmp_path / ("d" * 300) / "x.csv"
    assert refusal(deep) == (
        f"output file {str(deep)!r} cannot be written: the file name is too long"
    )
    assert refusal(tmp_path) == f"output file {str(tmp_path)!r} is a folder"
    (tmp_path / "link").symlink_to(tmp_path)
    assert refusal(tmp_path / "link") == f"output file {str(tmp_path / 'link')!r} is a folder"

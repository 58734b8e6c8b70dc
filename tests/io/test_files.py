"""The output-path policy (scanvib.io.files): collisions, protected inputs, leftovers."""

from __future__ import annotations

import errno
import os
import re
import stat
import subprocess
import sys
from pathlib import Path
from typing import IO

import pytest

from scanvib.errors import OutputError, WriteError
from scanvib.gateway.reading import read_json, read_toml
from scanvib.io import files
from scanvib.io.files import Outputs, atomic_open, batch, prepare_dir, write_bytes_with, write_text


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
    # The temporary name adds ".", ".<pid of up to 7 digits>.", 8 random characters, ".tmp".
    longest = limit - (1 + 1 + 7 + 1 + 8 + 4)
    with pytest.raises(OutputError, match=f"file name is too long; allowed: at most {longest}"):
        Outputs().file("--out", tmp_path / ("x" * (longest - 3) + ".csv"))
    path = Outputs().file("--out", tmp_path / ("x" * (longest - 4) + ".csv"))
    write_text(path, "fits")  # the temporary file's name fits too
    assert path.read_text() == "fits"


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
    files.reset()  # another command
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


def listing(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_a_writer_that_fails_midway_leaves_no_temporary_file(tmp_path: Path) -> None:
    """The old file stays whole, a new name is not created, and no ``.NAME.*.tmp`` is left."""
    old = tmp_path / "fig.png"
    old.write_bytes(b"the old figure")

    def half_then_bug(handle: IO[bytes]) -> None:
        handle.write(b"half a figure")
        raise RuntimeError("a bug in the writer")

    for path in (old, tmp_path / "new.png"):
        with pytest.raises(RuntimeError, match="a bug in the writer"):
            write_bytes_with(path, half_then_bug)
    assert listing(tmp_path) == ["fig.png"]
    assert old.read_bytes() == b"the old figure"


def test_a_full_disk_is_a_write_error_naming_the_file(tmp_path: Path) -> None:
    def full(handle: IO[bytes]) -> None:
        handle.write(b"x")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    with pytest.raises(WriteError) as caught:
        write_bytes_with(tmp_path / "o" / "fig5.png", full)
    path = str(tmp_path / "o" / "fig5.png")
    assert str(caught.value) == f"cannot write {path!r}: No space left on device"
    assert caught.value.exit_status == 74
    assert listing(tmp_path / "o") == []


def test_an_error_about_another_file_is_not_a_write_error(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError), atomic_open(tmp_path / "out.csv") as handle:
        handle.write("a,b\n")
        open(tmp_path / "missing-chunk.csv").close()  # the writer's own read failed
    assert listing(tmp_path) == []


def dead_pid() -> int:
    """The pid of a process that has finished (and was reaped)."""
    child = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                           capture_output=True, text=True, check=True)  # fmt: skip
    return int(child.stdout)


def test_temporary_names_carry_the_pid_and_stale_ones_are_removed(tmp_path: Path) -> None:
    seen: list[str] = []
    with atomic_open(tmp_path / "run.csv") as handle:
        seen = [p.name for p in tmp_path.iterdir()]
        handle.write("t\n")
    assert len(seen) == 1 and seen[0].startswith(f".run.csv.{os.getpid()}.")
    assert seen[0].endswith(".tmp")
    gone = dead_pid()
    stale = tmp_path / f".run.csv.{gone}.abcd1234.tmp"  # a writer killed by SIGKILL
    alive = tmp_path / f".run.csv.{os.getppid()}.abcd1234.tmp"  # a writer still at work
    other = tmp_path / f".other.csv.{gone}.abcd1234.tmp"  # another output's: not this write's
    user = tmp_path / ".run.csv.notes.tmp"  # not a temporary name of scanvib's
    for path in (stale, alive, other, user):
        path.write_text("half")
    files.reset()  # the next command
    write_text(tmp_path / "run.csv", "t\n1\n")
    assert not stale.exists()
    assert alive.exists() and other.exists() and user.exists()
    assert (tmp_path / "run.csv").read_text() == "t\n1\n"


@pytest.mark.parametrize("kind", ["symlink", "fifo", "device", "dangling"])
def test_special_files_and_links_are_refused_as_outputs(tmp_path: Path, kind: str) -> None:
    path = tmp_path / "out.csv"
    target = tmp_path / "target.csv"
    target.write_text("user data")
    if kind == "symlink":
        path.symlink_to(target)
        said = "is a symbolic link"
    elif kind == "dangling":
        path.symlink_to(tmp_path / "nowhere.csv")
        said = "is a symbolic link"
    elif kind == "fifo":
        os.mkfifo(path)
        said = "is a FIFO (named pipe)"
    else:
        if os.geteuid() != 0:
            pytest.skip("making a device node needs root")
        os.mknod(path, stat.S_IFCHR | 0o600, os.makedev(1, 3))
        said = "is a character device"
    before = os.lstat(path)
    message = f"--out {str(path)!r} {said}; allowed: a regular file or a new name"
    with pytest.raises(OutputError) as caught:
        Outputs().file("--out", path)
    assert str(caught.value) == message
    with pytest.raises(OutputError, match=re.escape(said)):
        write_text(path, "replaced")
    after = os.lstat(path)
    assert (after.st_ino, after.st_mode) == (before.st_ino, before.st_mode)
    assert target.read_text() == "user data"
    assert not (tmp_path / "nowhere.csv").exists()


def test_a_sidecar_that_is_a_device_is_refused(tmp_path: Path) -> None:
    os.mkfifo(tmp_path / "run.json")
    with pytest.raises(OutputError, match=r"the sidecar of --out .*run.json' is a FIFO"):
        Outputs().file("--out", tmp_path / "run.csv", sidecar=True)


def test_a_failed_batch_leaves_the_older_set_whole(tmp_path: Path) -> None:
    for name in ("a.csv", "b.csv"):
        (tmp_path / name).write_text(f"old {name}")
    with pytest.raises(WriteError), batch():
        write_text(tmp_path / "a.csv", "new a.csv")
        write_text(tmp_path / "c.csv", "new c.csv")
        assert (tmp_path / "a.csv").read_text() == "old a.csv"  # nothing renamed yet
        write_bytes_with(tmp_path / "b.csv", lambda h: (_ for _ in ()).throw(
            OSError(errno.ENOSPC, "No space left on device")))  # fmt: skip
    assert listing(tmp_path) == ["a.csv", "b.csv"]
    assert [(tmp_path / n).read_text() for n in ("a.csv", "b.csv")] == ["old a.csv", "old b.csv"]
    with batch():
        write_text(tmp_path / "a.csv", "new a.csv")
        write_text(tmp_path / "c.csv", "new c.csv")
    assert listing(tmp_path) == ["a.csv", "b.csv", "c.csv"]
    assert (tmp_path / "a.csv").read_text() == "new a.csv"


def test_a_failed_command_removes_what_it_created_and_only_that(tmp_path: Path) -> None:
    replaced, user = tmp_path / "replaced.csv", tmp_path / "user.txt"
    replaced.write_text("old")
    user.write_text("mine")
    write_text(replaced, "new")
    write_text(tmp_path / "out" / "deep" / "new.csv", "new")
    write_text(tmp_path / "new.csv", "new")
    files.remove_created_dirs()  # the CLI's call after a failure
    assert listing(tmp_path) == ["replaced.csv", "user.txt"]
    assert replaced.read_text() == "new"  # a complete file, not removed
    assert user.read_text() == "mine"


def test_a_created_file_replaced_by_someone_else_is_kept(tmp_path: Path) -> None:
    path = write_text(tmp_path / "new.csv", "ours")
    os.unlink(path)
    path.write_text("someone else's")
    files.discard_created()
    assert path.read_text() == "someone else's"


def test_an_interrupted_command_keeps_the_files_it_finished(tmp_path: Path) -> None:
    write_text(tmp_path / "out" / "chunk-0.csv", "finished")
    prepare_dir(tmp_path / "empty")
    try:
        raise KeyboardInterrupt
    except KeyboardInterrupt:
        files.remove_created_dirs()  # as the CLI's Ctrl-C branch does
    assert listing(tmp_path) == ["out"]
    assert (tmp_path / "out" / "chunk-0.csv").read_text() == "finished"


def test_every_file_read_is_an_input_no_output_may_replace(tmp_path: Path) -> None:
    """A file read through the reading gateway is protected once the outputs are declared."""
    scenario = tmp_path / "sc" / "mine.toml"
    scenario.parent.mkdir()
    scenario.write_text("[plant]\nd = 0.8\n")
    read_toml(scenario, what=f"scenario {str(scenario)!r}")
    out = Outputs()
    with pytest.raises(OutputError, match=r"--out .* is the same file as the input scenario"):
        out.file("--out", scenario)
    with pytest.raises(OutputError, match=r"the input scenario .* lies in the output folder"):
        out.folder("--out", scenario.parent)
    late = tmp_path / "late.toml"
    late.write_text("a = 1\n")
    read_toml(late)  # read after the outputs were declared: protected at once
    with pytest.raises(OutputError, match="is one of the inputs"):
        write_text(late, "replaced")
    assert scenario.read_text() == "[plant]\nd = 0.8\n" and late.read_text() == "a = 1\n"


def test_a_command_reads_back_its_own_outputs_freely(tmp_path: Path) -> None:
    out = Outputs()
    manifest = out.file("--out", tmp_path / "sweep.csv", sidecar=True).with_suffix(".json")
    parts = out.folder("the parts folder", tmp_path / "sweep.csv.parts")
    write_text(manifest, '{"a": 1}')
    write_text(parts / "chunk-0.toml", "a = 1\n")
    read_json(manifest)
    read_toml(parts / "chunk-0.toml")
    write_text(manifest, '{"a": 2}')
    write_text(parts / "chunk-0.toml", "a = 2\n")
    assert manifest.read_text() == '{"a": 2}'


def test_reads_outside_a_command_protect_nothing(tmp_path: Path) -> None:
    """A library caller (no Outputs declared) may read and rewrite its own file."""
    path = write_text(tmp_path / "design.toml", "a = 1\n")
    read_toml(path)
    write_text(path, "a = 2\n")
    assert path.read_text() == "a = 2\n"


def test_an_output_folder_is_checked_writable_when_claimed(tmp_path: Path) -> None:
    (tmp_path / "afile").write_text("a user's file")
    out = Outputs()
    with pytest.raises(OutputError, match=r"output folder .*afile/rep' is not writable"):
        out.folder("--report", tmp_path / "afile" / "rep")  # fails for root too
    out.folder("--report", tmp_path / "rep")
    assert (tmp_path / "rep").is_dir()  # made now, so known writable before any work
    files.remove_created_dirs()
    assert listing(tmp_path) == ["afile"]

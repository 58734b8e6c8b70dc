"""The CLI's last line (issue 23, classes 3, 4 and 12): what main() prints and returns.

Every message is one line with its control characters escaped; standard
output that refuses a write (``> /dev/full``, a closed stdout) is exit 74
with one line; a refusal whose stderr is full keeps its own status; an
argument that is not UTF-8 and an empty path are refused by name.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from scanvib.cli import EXIT_IO, main, parser, runs
from scanvib.errors import ConfigError, WriteError
from test_hostile import ERROR, Cli, cli, refused  # noqa: F401 (cli: a fixture)

SCRIPT = Path(sys.executable).parent / "scanvib"


def command() -> list[str]:
    return [str(SCRIPT)] if SCRIPT.exists() else [sys.executable, "-m", "scanvib"]


def run_process(
    cwd: Path, *argv: str | bytes, stdout: object = subprocess.PIPE, stderr: object = None
) -> subprocess.CompletedProcess[bytes]:
    """``scanvib ARGV`` in a fresh process (bytes arguments pass as they are)."""
    return subprocess.run(
        [*command(), *argv], cwd=cwd, stdout=stdout,
        stderr=subprocess.PIPE if stderr is None else stderr, timeout=120,
    )  # fmt: skip


def test_exit_io_is_the_write_error_status() -> None:
    assert EXIT_IO == WriteError.exit_status == 74


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_stdout_on_a_full_device_is_one_line_and_exit_74(tmp_path: Path) -> None:
    with open("/dev/full", "wb") as full:
        done = run_process(tmp_path, "config", stdout=full)
    assert done.returncode == 74, done
    assert done.stderr.decode() == (
        "scanvib: error: cannot write to standard output: No space left on device\n"
    )


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_help_on_a_full_device_is_exit_74_too(tmp_path: Path) -> None:
    with open("/dev/full", "wb") as full:
        done = run_process(tmp_path, "--help", stdout=full)
    assert done.returncode == 74 and done.stderr.count(b"\n") == 1, done


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_simulate_into_a_full_stdout_keeps_no_output_file(tmp_path: Path) -> None:
    """The metrics cannot be delivered: the command failed, and its files go."""
    with open("/dev/full", "wb") as full:
        done = run_process(
            tmp_path, "simulate", "--duration", "1.5", "--set", "simulation.window_start=0.5",
            "--out", "run.csv", stdout=full,
        )  # fmt: skip
    assert done.returncode == 74 and b"standard output" in done.stderr, done
    assert not list(tmp_path.iterdir())


def test_a_closed_stdout_is_exit_74(tmp_path: Path) -> None:
    done = subprocess.run(
        [*command(), "config"], cwd=tmp_path, stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE, timeout=120, preexec_fn=lambda: os.close(1),
    )  # fmt: skip
    assert done.returncode == 74, done
    assert done.stderr.decode().startswith(ERROR + " cannot write to standard output"), done


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
@pytest.mark.parametrize(
    ("argv", "status"),
    [
        pytest.param(("simulate", "--alpha", "x"), 2, id="refusal"),
        pytest.param(("simulate", "--no-such-flag"), 2, id="usage"),
        pytest.param(("config",), 0, id="success"),
    ],
)
def test_a_full_stderr_keeps_the_exit_status(
    tmp_path: Path, argv: tuple[str, ...], status: int
) -> None:
    with open("/dev/full", "wb") as full:
        done = run_process(tmp_path, *argv, stderr=full)
    assert done.returncode == status, done


def test_an_output_name_that_is_not_utf8_is_refused(tmp_path: Path) -> None:
    done = run_process(tmp_path, "simulate", "--out", b"\xff.csv")
    assert done.returncode == 2, done
    assert done.stderr.decode() == (
        "scanvib: error: --out '\\xff.csv' is not valid UTF-8; allowed: names and values in "
        "UTF-8 (the command line is text)\n"
    )
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    ("argv", "where"),
    [
        (["simulate", "--out=\udcff.csv"], "--out '\\xff.csv'"),
        (["simulate", "--set", "plant.d=\udce9"], "--set 'plant.d=\\xe9'"),
        (["identify", "log\udcff.csv", "--out", "p.toml"], "argument 2 'log\\xff.csv'"),
    ],
)
def test_undecodable_arguments_are_named(cli: Cli, argv: list[str], where: str) -> None:  # noqa: F811
    res = refused(cli, *argv, fields=(where, "UTF-8"))
    assert res.message.isprintable()


def path_arguments() -> list[tuple[str, str]]:
    """Every (command, option) that names a file or folder, from the parser itself."""
    built = parser.build_parser()
    sub = next(a for a in built._actions if a.dest == "command")
    found = []
    for name, each in sub.choices.items():
        for action in each._actions:
            if action.dest in parser.PATH_OPTIONS:
                found.append((name, action.option_strings[0] if action.option_strings else ""))
    return found


def test_the_path_options_are_the_ones_the_commands_have() -> None:
    """Each name of PATH_OPTIONS is an argument of some command (no stale entry)."""
    built = parser.build_parser()
    sub = next(a for a in built._actions if a.dest == "command")
    dests = {a.dest for each in sub.choices.values() for a in each._actions}
    assert set(parser.PATH_OPTIONS) <= dests
    assert len(path_arguments()) >= 25  # --config of every command, and the rest


@pytest.mark.parametrize(("name", "option"), path_arguments())
def test_an_empty_path_is_refused_by_name(cli: Cli, name: str, option: str) -> None:  # noqa: F811
    argv = [name, option, ""] if option else [name, ""]
    res = refused(cli, *argv, fields=("is empty", "allowed"))
    assert (option or "argument") in res.message, res


def test_messages_escape_control_characters(cli: Cli, monkeypatch: pytest.MonkeyPatch) -> None:  # noqa: F811
    """Whatever a message quotes (a name, a value) reaches the terminal escaped."""

    def hostile(args: object) -> int:
        raise ConfigError("file 'a\x1b[2J\rb\x07.toml' is bad")

    monkeypatch.setattr(runs, "cmd_config", hostile)
    res = refused(cli, "config")
    assert res.message == "scanvib: error: file 'a\\x1b[2J\\rb\\x07.toml' is bad", res


def test_internal_errors_are_escaped_too(cli: Cli, monkeypatch: pytest.MonkeyPatch) -> None:  # noqa: F811
    def broken(args: object) -> int:
        raise RuntimeError("bug\x1b]0;title\x07")

    monkeypatch.setattr(runs, "cmd_config", broken)
    res = cli.run("config")
    assert res.code == 70 and "\x1b" not in res.err and "\x07" not in res.err, res
    assert "bug\\x1b]0;title\\x07" in res.err


def test_usage_errors_escape_the_argument(cli: Cli) -> None:  # noqa: F811
    res = cli.run("simulate", "\x1b[31mred")
    assert res.code == 2 and "\x1b" not in res.err and "\\x1b[31mred" in res.err, res


def test_stdout_and_stderr_are_given_back(capsys: pytest.CaptureFixture[str]) -> None:
    before = sys.stdout, sys.stderr
    assert main(["config", "--set", "plant.d=0.5"]) == 0
    assert (sys.stdout, sys.stderr) == before
    assert "d = 0.5" in capsys.readouterr().out


def test_check_argv_accepts_any_utf8() -> None:
    parser.check_argv(["simulate", "--out", "résultat ü 日本.csv", "--set", "a=b"])

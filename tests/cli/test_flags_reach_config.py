"""Every named parameter flag of every command reaches its configuration key (issue 23).

A flag that argparse accepts but that no code maps to a key is silently ignored
(``--xi 0.3`` would run with the preset's ξ). These tests walk the real parser
(:func:`scanvib.cli.build_parser`): for each command and each flag of its
parameters group (all but ``--preset``, ``--config`` and ``--set``, which are not
one key), they give a value different from the one the command would use, run
the command's own handler up to the point where it has assembled its
configuration, and check that the configuration carries the value at the flag's
key and that no other key moved. ``scanvib config`` is checked end to end too:
its TOML output carries every flag's value.
"""

from __future__ import annotations

import argparse
import dataclasses
import tomllib
from pathlib import Path
from typing import Any

import pytest

import scanvib.cli.common as common
from scanvib.cli import FLAG_KEYS, build_parser, main
from scanvib.config.params import Config

#: Settings a flag needs to take effect (``scanvib config`` refuses it otherwise).
TAKES_EFFECT_WITH = {"passive_input": ["--controller", "passive"]}

#: Flags of the parameters group that are not one configuration key.
NOT_ONE_KEY = {"preset", "config", "overrides", "help"}


def subcommands() -> dict[str, argparse.ArgumentParser]:
    """The parser of every command, by name."""
    parser = build_parser()
    (sub,) = (a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def parameter_flags(p: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    """The named parameter flags of a command: dest → action (its parameters group)."""
    (group,) = (g for g in p._action_groups if (g.title or "").startswith("parameters"))
    return {a.dest: a for a in group._group_actions if a.dest not in NOT_ONE_KEY}


#: Where the flag's name alone does not say its key: ``--controller KIND`` is the kind, and
#: ``--duration`` is the run's length (``faults.duration`` is the injected fault's).
NAMED_OTHERWISE = {"controller": ("controller", "kind"), "duration": ("simulation", "duration")}


def expected_key(dest: str) -> tuple[str, str]:
    """The key a flag must reach, from its name: the one section of Config with that key.

    Independent of :data:`scanvib.cli.FLAG_KEYS`, which these tests check.
    """
    if dest in NAMED_OTHERWISE:
        return NAMED_OTHERWISE[dest]
    config = Config()
    sections = [
        f.name
        for f in dataclasses.fields(config)
        if dest in {g.name for g in dataclasses.fields(getattr(config, f.name))}
    ]
    assert len(sections) == 1, f"--{dest}: key in sections {sections}; add it to NAMED_OTHERWISE"
    return sections[0], dest


COMMANDS = subcommands()
CASES = [(name, dest) for name, p in COMMANDS.items() for dest in parameter_flags(p)]


def required_argv(p: argparse.ArgumentParser, tmp: Path) -> list[str]:
    """Values for a command's positional arguments and required options (paths in ``tmp``)."""
    argv: list[str] = []
    for a in p._actions:
        if a.option_strings and not a.required:
            continue
        if isinstance(a, argparse._HelpAction):
            continue
        value = "1" if a.type in (int, float) else str(tmp / f"{a.dest}.x")
        argv += [value] if not a.option_strings else [a.option_strings[0], value]
    return argv


class Assembled(Exception):  # noqa: N818 (a signal, not an error)
    """Raised in place of going on once the handler has assembled its configuration."""

    def __init__(self, config: Config) -> None:
        super().__init__("assembled")
        self.config = config


def handler_config(
    monkeypatch: pytest.MonkeyPatch, command: str, argv: list[str], tmp: Path
) -> Config:
    """The configuration the command's handler assembles from ``argv`` (plus required args)."""
    real = common.assemble

    def stop(*args: Any, **kwargs: Any) -> Any:
        raise Assembled(real(*args, **kwargs).config)

    monkeypatch.setattr(common, "assemble", stop)
    args = build_parser().parse_args([command, *required_argv(COMMANDS[command], tmp), *argv])
    with pytest.raises(Assembled) as caught:
        args.handler(args)
    monkeypatch.setattr(common, "assemble", real)
    return caught.value.config


def other_value(action: argparse.Action, current: Any) -> tuple[list[str], Any]:
    """Command-line words giving the flag a value other than ``current``, and that value."""
    flag = action.option_strings[0]
    if isinstance(action, argparse.BooleanOptionalAction):
        want = not current
        return ([flag] if want else [f"--no-{flag.removeprefix('--')}"]), want
    if isinstance(current, bool):
        raise AssertionError(f"{flag}: a bool key needs a --flag/--no-flag pair")
    if isinstance(current, str):
        choices = {"controller": ("passive", "paper"), "solver": ("reference", "rk4")}
        key = "solver" if action.dest == "solver" else "controller"
        if action.dest == "passive_input":
            return [flag, "0.125"], 0.125
        want = next(c for c in choices[key] if c != current)
        return [flag, want], want
    value = 0.5 * float(current) if current else 0.125  # positive keys stay positive
    return [flag, repr(value)], value


def test_every_named_flag_has_a_key_and_every_key_a_flag() -> None:
    for name, p in COMMANDS.items():
        dests = set(parameter_flags(p))
        assert dests == set(FLAG_KEYS), f"scanvib {name}: flags {sorted(dests ^ set(FLAG_KEYS))}"
    for dest, key in FLAG_KEYS.items():
        assert key == expected_key(dest), f"--{dest}"
    assert len(set(FLAG_KEYS.values())) == len(FLAG_KEYS)  # no two flags on one key


def test_the_walk_sees_every_command() -> None:
    # The commands as `scanvib --help` lists them (its usage line names every choice).
    usage = build_parser().format_usage()
    listed = set(usage[usage.index("{") + 1 : usage.index("}")].split(","))
    assert listed == set(COMMANDS) and {"config", "simulate", "identify", "ui"} <= listed
    assert len(CASES) == len(COMMANDS) * len(FLAG_KEYS)


@pytest.mark.parametrize(("command", "dest"), CASES, ids=[f"{c}--{d}" for c, d in CASES])
def test_the_flag_reaches_its_key(
    command: str, dest: str, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    action = parameter_flags(COMMANDS[command])[dest]
    section, key = expected_key(dest)
    base = handler_config(monkeypatch, command, [], tmp_path)
    current = getattr(getattr(base, section), key)
    words, want = other_value(action, current)
    assert want != current
    got = handler_config(monkeypatch, command, words, tmp_path)
    assert getattr(getattr(got, section), key) == want, f"scanvib {command} {' '.join(words)}"
    moved = {
        (s, k)
        for s, values in got.to_dict().items()
        for k, v in values.items()
        if v != base.to_dict()[s][k]
    }
    assert moved == {(section, key)}, f"scanvib {command} {' '.join(words)} moved {moved}"


@pytest.mark.parametrize("preset", ["paper"])  # mems: a sampled run prints no solver
def test_scanvib_config_prints_every_flag_at_its_key(
    preset: str, capsys: pytest.CaptureFixture[str]
) -> None:
    flags = parameter_flags(COMMANDS["config"])
    for dest in flags:
        section, key = expected_key(dest)
        context = ["--preset", preset, *TAKES_EFFECT_WITH.get(dest, [])]
        assert main(["config", *context]) == 0
        base = tomllib.loads(capsys.readouterr().out)
        words, want = other_value(flags[dest], base[section].get(key))  # None: not printed
        assert main(["config", *context, *words]) == 0, words
        printed = tomllib.loads(capsys.readouterr().out)
        assert printed[section][key] == want, f"scanvib config --preset {preset} {words}"
        # The TOML lists the keys of the chosen controller kind only: compare those in both.
        moved = {
            (s, k)
            for s, values in printed.items()
            for k, v in values.items()
            if k in base.get(s, {}) and v != base[s][k]
        }
        moved |= {(section, key)} if key not in base[section] else set()
        assert moved == {(section, key)}, f"{words} moved {moved}"

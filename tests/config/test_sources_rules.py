"""The rules of the configuration sources, each refusal to its words (issue 23).

Mutation testing of the config room left alive: a control character let through
in an override, a refusal that no longer says which value or what is allowed,
the library's ``overrides`` forms, a file value equal to the preset's counted as
set. Each test gives one input to :mod:`scanvib.config.sources` and checks the
value it builds or the one line it refuses with.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from scanvib.config.params import PRESETS, SECTIONS, section_fields
from scanvib.config.sources import (
    MAX_CONFIG_BYTES,
    apply,
    assemble,
    build,
    load_config,
    load_toml,
    parse_override,
    parse_value,
    split_key,
)
from scanvib.errors import ConfigError, ParameterError

ON_ONE_LINE = "allowed: one TOML value on one line"


def refused(call: Callable[..., object], *args: object, **kwargs: object) -> str:
    with pytest.raises(ConfigError) as caught:
        call(*args, **kwargs)
    return str(caught.value)


@pytest.mark.parametrize("bad", ["\x00", "\x1f", "\n", "\r", "\x7f", "\x1b"])
def test_an_override_with_a_control_character_is_refused(bad: str) -> None:
    text = f"1{bad}2"
    assert refused(parse_value, text) == (
        f"override value {text!r} holds the control character {bad!r}; {ON_ONE_LINE}"
    )


@pytest.mark.parametrize(
    ("text", "value"),
    [("\t2", 2), ("2\t", 2), ("a b", "a b"), ("fast", "fast"), ("[[1]]", [[1]]), ("1e3", 1e3)],
)
def test_tabs_spaces_and_bare_words_are_values(text: str, value: object) -> None:
    got = parse_value(text)
    assert got == value and type(got) is type(value)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[" * 40 + "]" * 40, "nests values more than 32 deep; allowed: at most 32 levels"),
        ("[" * 3000 + "]" * 3000, "nests values more than 32 deep; allowed: at most 32 levels"),
        ("1" * 25, "holds an integer of 25 digits; allowed: at most 20 digits"),
        ("1" * 5000, "holds an integer of more than 20 digits; allowed: at most 20 digits"),
    ],
)
def test_an_override_is_held_to_the_limits_of_a_file(text: str, message: str) -> None:
    assert refused(parse_value, text) == f"override value {message}"


def test_overrides_split_into_section_key_and_value() -> None:
    assert parse_override(" controller.beta = 12 ") == ("controller", "beta", 12)
    assert refused(parse_override, "controller.beta") == (
        "override 'controller.beta' is invalid; allowed: section.key=value"
    )
    assert refused(parse_override, "beta=3") == (
        "override key 'beta' is invalid; allowed: section.key"
    )
    assert refused(parse_override, "controller.beta=1\x01") == (
        f"controller.beta: override value '1\\x01' holds the control character '\\x01'; "
        f"{ON_ONE_LINE}"
    )


def test_the_key_is_split_at_its_first_dot_and_the_value_at_its_first_equals() -> None:
    keys = ", ".join(SECTIONS["controller"].__dataclass_fields__)
    assert refused(split_key, "controller.beta.x") == (
        f"unknown key controller.beta.x; allowed in [controller]: {keys}"
    )
    assert parse_override("controller.kind=a=b") == ("controller", "kind", "a=b")


def test_a_config_file_is_named_and_held_to_its_size(tmp_path: Path) -> None:
    assert refused(load_toml, tmp_path) == (
        f"config file {str(tmp_path)!r} is a folder; allowed: a TOML file"
    )
    big = tmp_path / "big.toml"
    big.write_text("# " + "x" * MAX_CONFIG_BYTES + "\n", encoding="utf-8")
    assert refused(load_toml, big).startswith(f"config file {str(big)!r} ")
    small = tmp_path / "small.toml"
    small.write_text("# " + "x" * (MAX_CONFIG_BYTES - 40) + "\n[controller]\nbeta = 3.0\n")
    assert load_toml(small) == {"controller": {"beta": 3.0}}


def test_the_defaults_of_assemble_and_build() -> None:
    assert assemble().config == PRESETS["paper"] and assemble().explicit == frozenset()
    assert build() == PRESETS["paper"]
    built = build(
        "paper", flags={"controller": {"beta": 11.0}}, defaults={"reference": {"xi": 0.5}}
    )
    assert (built.controller.beta, built.reference.xi) == (11.0, 0.5)


def test_section_fields_give_each_default() -> None:
    config = PRESETS["paper"]
    for section in SECTIONS:
        fields = section_fields(section)
        assert set(fields) == set(SECTIONS[section].__dataclass_fields__)
        for name, meta in fields.items():
            assert meta["default"] == getattr(SECTIONS[section](), name), f"{section}.{name}"
            assert "kind" in meta
    assert section_fields("controller")["beta"]["default"] == config.controller.beta == 160.0


def test_unknown_sections_and_keys_list_what_is_allowed() -> None:
    assert split_key("controller.beta") == ("controller", "beta")
    sections = ", ".join(SECTIONS)
    assert refused(split_key, "nope.beta") == f"unknown section [nope]; allowed: {sections}"
    keys = ", ".join(SECTIONS["controller"].__dataclass_fields__)
    assert refused(split_key, "controller.gain") == (
        f"unknown key controller.gain; allowed in [controller]: {keys}"
    )


@pytest.mark.parametrize(
    ("entries", "kind"), [(3, "an int"), ([1], "a list"), ("x", "a str"), (1.5, "a float")]
)
def test_a_section_must_be_a_table(entries: object, kind: str) -> None:
    message = f"[controller] must be a table of keys, got {kind}; allowed: a table"
    assert refused(apply, PRESETS["paper"], {"controller": entries}) == message
    assert refused(assemble, "paper", defaults={"controller": entries}) == message
    sections = ", ".join(SECTIONS)
    assert refused(apply, PRESETS["paper"], {"nope": {}}) == (
        f"unknown section [nope]; allowed: {sections}"
    )


def test_apply_changes_only_the_keys_given() -> None:
    paper = PRESETS["paper"]
    got = apply(paper, {"controller": {"beta": 10.0}, "reference": {"xi": 0.5}})
    assert got.controller.beta == 10.0 and got.reference.xi == 0.5
    expected = paper.to_dict()
    expected["controller"]["beta"], expected["reference"]["xi"] = 10.0, 0.5
    assert got.to_dict() == expected


def test_a_file_value_counts_as_set_only_when_it_changes_the_preset(tmp_path: Path) -> None:
    paper = PRESETS["paper"]
    path = tmp_path / "c.toml"
    path.write_text(
        f"[controller]\nbeta = {paper.controller.beta!r}\nalpha = 7.5\n"
        f"[reference]\nxi = {paper.reference.xi!r}\n",
        encoding="utf-8",
    )
    built = assemble("paper", path, flags={"simulation": {"dt": 5e-5}},
                     overrides=["controller.T=0.5"])  # fmt: skip
    assert built.explicit == {"controller.alpha", "simulation.dt", "controller.T"}
    assert built.config.controller.alpha == 7.5 and built.config.controller.T == 0.5
    # Precedence: the file over the defaults, flags over the file, --set over the flags.
    path.write_text("[controller]\nbeta = 20.0\nalpha = 7.5\n", encoding="utf-8")
    flags, defaults = {"controller": {"alpha": 8.0}}, {"controller": {"beta": 30.0}}
    built = assemble("paper", path, flags, ["controller.alpha=9"], defaults)
    assert (built.config.controller.beta, built.config.controller.alpha) == (20.0, 9.0)
    path.write_text("[controller]\nbeta = 'fast'\n", encoding="utf-8")  # unusable: a change
    with pytest.raises(ParameterError):
        assemble("paper", path)


def test_load_config_takes_every_form_of_overrides(tmp_path: Path) -> None:
    assert load_config(overrides={"controller.beta": 12.0}).controller.beta == 12.0
    assert load_config(overrides={"controller": {"beta": 13.0}}).controller.beta == 13.0
    assert load_config(overrides=["controller.beta=14"]).controller.beta == 14.0
    assert load_config(overrides=("controller.beta=15",)).controller.beta == 15.0
    assert load_config(preset="mems").controller.sample_rate == 1000.0
    path = tmp_path / "c.toml"
    path.write_text("[controller]\nbeta = 16.0\n", encoding="utf-8")
    assert load_config(path, overrides={"controller.alpha": 3}).controller.beta == 16.0


def test_load_config_refuses_malformed_overrides() -> None:
    assert refused(load_config, overrides="controller.beta=1") == (
        "overrides = 'controller.beta=1' is invalid; allowed: a mapping of section.key to "
        "values or a sequence of 'section.key=value' items"
    )
    assert refused(load_config, overrides=[3]) == (
        "overrides item 3 is invalid; allowed: 'section.key=value' text"
    )
    assert refused(load_config, overrides={3: 1}) == (
        "overrides key 3 is invalid; allowed: section.key"
    )
    deep: object = 1
    for _ in range(40):
        deep = [deep]
    assert refused(load_config, overrides={"controller": {"beta": deep}}) == (
        "overrides 'controller.beta' nests values more than 32 deep; allowed: at most 32 levels"
    )
    assert refused(load_config, overrides={"controller.beta": 10**30}) == (
        "overrides 'controller.beta' holds an integer of 31 digits; allowed: at most 20 digits"
    )
    assert refused(load_config, overrides={"beta": 3}) == (
        "override key 'beta' is invalid; allowed: section.key"
    )
    with pytest.raises(ParameterError) as caught:  # a key with a dot takes the value as it is
        load_config(overrides={"controller.beta": {"x": 1}})
    assert str(caught.value).startswith("controller.beta = {'x': 1} is not a number")
    sections = ", ".join(SECTIONS)
    assert refused(load_config, overrides={"nope": {"beta": 1}}) == (
        f"unknown section [nope]; allowed: {sections}"
    )
    assert refused(load_config, preset="fast") == "unknown preset 'fast'; allowed: mems, paper"

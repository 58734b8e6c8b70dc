"""Configuration sources: presets, TOML files, overrides and the TOML dump."""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

import pytest

from scanvib.config.params import Config
from scanvib.config.sources import build, load_config, parse_override, to_toml
from scanvib.errors import ConfigError, ParameterError


def test_toml_round_trip(paper: Config, tmp_path: Path) -> None:
    path = tmp_path / "c.toml"
    for changed in (
        paper.with_values("controller", beta=42.0),
        paper.with_values("controller", kind="passive", passive_input=29.2),
    ):
        path.write_text(to_toml(changed))
        assert build("paper", path) == changed
    data = tomllib.loads(to_toml(paper))
    assert set(data) >= {"plant", "controller", "reference", "simulation", "actuator"}
    for key in ("bt_mt", "ct_mt", "ks_ms", "cs_ms", "d", "linear"):
        assert key in data["plant"]
    for key in ("kind", "alpha", "beta", "T", "feedforward"):
        assert key in data["controller"]
    for key in ("duration", "dt", "window_start"):
        assert key in data["simulation"]


def test_toml_shows_inert_keys_as_comments(paper: Config) -> None:
    """Every key is in the text; those that take no effect only as comments naming their switch."""
    text = to_toml(paper)
    data = tomllib.loads(text)
    assert "passive_input" not in data["controller"]
    assert "# passive_input = \"matched\"  (no effect without controller.kind = 'passive')" in text
    assert "reference_rtol" not in data["simulation"]  # only the reference solver uses it
    for section, entries in paper.to_dict().items():
        for key in entries:
            assert key in data.get(section, {}) or f"# {key} = " in text, (section, key)


def test_precedence_file_then_flags_then_set(tmp_path: Path) -> None:
    path = tmp_path / "c.toml"
    path.write_text("[controller]\nbeta = 10.0\nalpha = 5.0\n")
    config = build(
        "paper",
        path,
        flags={"controller": {"beta": "20"}},
        overrides=["controller.beta=30", "plant.linear=true", "controller.feedforward=true"],
    )
    assert config.controller.beta == 30.0
    assert config.controller.alpha == 5.0
    assert config.plant.linear is True
    assert config.controller.feedforward is True


def test_settings_that_take_no_effect_are_refused(tmp_path: Path) -> None:
    """α from a file with a passive controller, a friction law on the linear plant, ..."""
    path = tmp_path / "c.toml"
    path.write_text("[controller]\nalpha = 5.0\n")
    with pytest.raises(ParameterError, match=r"controller\.alpha = 5 has no effect while "
                       r"controller\.kind = 'passive'.*controller\.kind = 'paper'"):  # fmt: skip
        build("paper", path, overrides=["controller.kind=passive"])
    # The same value as the base below the file is not a setting (files from `config` load).
    path.write_text("[controller]\nalpha = 60.0\nkind = 'passive'\n")
    assert build("paper", path).controller.kind == "passive"
    with pytest.raises(ParameterError, match=r"plant\.friction = 'coulomb'.*plant\.linear"):
        build("paper", overrides=["plant.linear=true", "plant.friction=coulomb"])
    with pytest.raises(ParameterError, match=r"sensors\.head_acc_bias.*sensors\.enabled = true"):
        build("mems", overrides=["sensors.enabled=false", "sensors.head_acc_bias=0.3"])
    # A preset's own values are not the user's: switching its sensors off is allowed.
    assert build("mems", overrides=["sensors.enabled=false"]).sensors.enabled is False


@pytest.mark.parametrize(
    ("item", "error", "text"),
    [
        ("plant.nope=1", ConfigError, "unknown key plant.nope"),
        ("nope.beta=1", ConfigError, "unknown section"),
        ("beta=1", ConfigError, "section.key"),
        ("controller.beta", ConfigError, "section.key=value"),
        ("controller.beta=nan", ParameterError, "controller.beta"),
    ],
)
def test_bad_overrides(item: str, error: type, text: str) -> None:
    with pytest.raises(error, match=text.replace(".", r"\.")):
        build("paper", overrides=[item])


def test_override_values_parse_as_toml() -> None:
    assert parse_override("controller.beta=1e2") == ("controller", "beta", 100.0)
    assert parse_override("controller.kind=passive") == ("controller", "kind", "passive")
    assert parse_override("plant.linear=false") == ("plant", "linear", False)


def test_unknown_preset_and_malformed_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="unknown preset 'nope'; allowed: mems, paper"):
        build("nope")
    bad = tmp_path / "bad.toml"
    bad.write_text("[plant\nks_ms = ")
    with pytest.raises(ConfigError, match="malformed TOML"):
        build("paper", bad)
    with pytest.raises(ConfigError, match="cannot be read"):
        build("paper", tmp_path / "missing.toml")


# --- issue 23: every value and file held to the limits of the one way in ------------------------


def refusal(call: object) -> str:
    with pytest.raises(ConfigError) as info:
        call()  # type: ignore[operator]
    message = str(info.value)
    assert "\n" not in message
    return message


@pytest.mark.parametrize(
    ("value", "problem"),
    [
        ("[" * 3000 + "]" * 3000, "nests values more than 32 deep; allowed: at most 32 levels"),
        ("[" * 3000, "nests values more than 32 deep; allowed: at most 32 levels"),
        ("{a = " * 40 + "1" + "}" * 40, "nests values more than 32 deep"),
        ("9" * 5000, "holds an integer of more than 20 digits; allowed: at most 20 digits"),
        ("-" + "9" * 21, "holds an integer of 21 digits; allowed: at most 20 digits"),
        ("[" + "9" * 30 + "]", "holds an integer of 30 digits"),
    ],
)
def test_a_set_value_beyond_the_limits_is_one_refusal_naming_the_key(
    value: str, problem: str
) -> None:
    message = refusal(lambda: build("paper", overrides=[f"plant.ks_ms={value}"]))
    assert message.startswith("plant.ks_ms: override value ") and problem in message


def test_set_values_within_the_limits_parse_as_before() -> None:
    assert parse_override("sensors.seed=" + "9" * 20)[2] == 10**20 - 1
    assert parse_override("plant.ks_ms=" + "[" * 31 + "]" * 31)[2] == nested_list(31)
    brackets = '"' + "[" * 100 + '"'  # brackets inside a string nest nothing
    assert parse_override(f"controller.kind={brackets}")[2] == "[" * 100
    assert parse_override("controller.kind=1_000x")[2] == "1_000x"  # not TOML: a bare string


def nested_list(depth: int) -> list[object]:
    value: list[object] = []
    for _ in range(depth - 1):
        value = [value]
    return value


@pytest.mark.parametrize(
    ("make", "problem"),
    [pytest.param(lambda: 10**5000, "holds an integer of more than 20 digits", id="5000-digits"),
     pytest.param(lambda: -(10**20), "holds an integer of 21 digits", id="21-digits"),
     pytest.param(lambda: nested_list(200), "nests values more than 32 deep", id="200-deep")],
)  # fmt: skip
def test_python_override_values_are_held_to_the_same_limits(make: object, problem: str) -> None:
    value = make()  # type: ignore[operator]
    for overrides in ({"sensors.seed": value}, {"sensors": {"seed": value}}):
        message = refusal(lambda overrides=overrides: load_config(overrides=overrides))
        assert message.startswith("overrides 'sensors.seed' ") and problem in message


def test_a_fifo_as_config_file_is_refused_at_once_and_never_opened(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    fifo = tmp_path / "a.fifo"
    os.mkfifo(fifo)

    def no_open(*args: object, **kw: object) -> object:
        raise AssertionError("the FIFO was opened")

    monkeypatch.setattr(os, "open", no_open)
    assert refusal(lambda: load_config(fifo)) == (
        f"config file {str(fifo)!r} is a FIFO (named pipe); allowed: a TOML file"
    )


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ("[plant]\nks_ms = " + "[" * 3000 + "]" * 3000, "nests values more than 32 deep"),
        ("[sensors]\nseed = " + "9" * 5000, "holds an integer of more than 20 digits"),
        ("[sensors]\nseed = 1" + "0" * 20, "holds an integer of 21 digits"),
    ],
)
def test_a_config_file_beyond_the_limits_is_one_refusal_naming_it(
    tmp_path: Path, text: str, problem: str
) -> None:
    path = tmp_path / "c.toml"
    path.write_text(text + "\n")
    message = refusal(lambda: load_config(path))
    assert message.startswith(f"config file {str(path)!r} {problem}; allowed: at most ")


def test_a_section_that_is_not_a_table_is_refused_without_its_value(tmp_path: Path) -> None:
    path = tmp_path / "c.toml"
    path.write_text('plant = ["Wq8secret"]\n')
    assert refusal(lambda: load_config(path)) == (
        "[plant] must be a table of keys, got a list; allowed: a table"
    )

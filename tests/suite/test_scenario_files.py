"""Scenario files of the long-scan suite (scanvib.suite), unit by unit and message by message.

The rules come from the module's documented file format (a ``[scenario]``
table with a one-line description, ``mode_error`` in [−0.5, 1], an optional
``nominal`` table; names of letters, digits, ``_ + -``), the base rig (the
``mems`` preset, 1 kHz causal hold, |u| ≤ 0.3, 30 s from 1 s), the seed rule
(sensors 1000 + k, plate 2000 + k) and the raster tail (5 m_t/c_t, at most 20 s).
"""

from __future__ import annotations

import os
import socket
from pathlib import Path

import pytest

from scanvib.config.params import PRESETS
from scanvib.errors import ConfigError, ParameterError
from scanvib.rig.scan import job_duration
from scanvib.suite import (
    ScenarioFile,
    build_scenario,
    load_suite,
    raster_tail,
    read_scenario,
    read_scenarios,
    sampled_base,
    seeded,
    suite_base,
)

SHIPPED = ["flat", "rough", "seams", "mode_-20", "mode_+20", "coulomb", "raster"]
HEAD = '[scenario]\ndescription = "a plate"\n'


def write(folder: Path, name: str, text: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def refusal(path: Path) -> str:
    with pytest.raises(ConfigError) as info:
        read_scenario(path)
    return str(info.value)


def test_the_base_rig_is_the_mems_preset_at_1_khz_with_the_causal_hold() -> None:
    base, mems = suite_base(), PRESETS["mems"]
    assert base.controller.sample_rate == 1000.0 and base.controller.delay is False
    assert base.actuator.u_max == 0.3
    assert (base.simulation.duration, base.simulation.window_start) == (30.0, 1.0)
    assert base.sensors == mems.sensors and base.plant == mems.plant
    paper = suite_base(PRESETS["paper"])  # another configuration under the same settings
    assert paper.plant == PRESETS["paper"].plant and paper.controller.sample_rate == 1000.0
    assert paper.actuator.u_max == 0.3 and paper.simulation.duration == 30.0


def test_a_continuous_base_is_sampled_at_1_khz_and_a_sampled_one_kept() -> None:
    continuous = PRESETS["paper"].with_values("controller", sample_rate=0.0)
    assert sampled_base(continuous).controller.sample_rate == 1000.0
    at_2k = PRESETS["paper"].with_values("controller", sample_rate=2000.0)
    assert sampled_base(at_2k) is at_2k


def test_seed_k_sets_the_sensors_and_the_plate_seeds() -> None:
    for k in (0, 7):
        c = seeded(suite_base(), k)
        assert (c.sensors.seed, c.surface.seed) == (1000 + k, 2000 + k)


@pytest.mark.parametrize("ct", [0.0, 0.1, 0.25, 0.55, 4.0])
def test_the_raster_tail_is_five_drive_time_constants_at_most_20_s(ct: float) -> None:
    config = suite_base().with_values("plant", ct_mt=ct)
    expected = 20.0 if ct == 0.0 else min(5.0 / ct, 20.0)
    assert raster_tail(config) == pytest.approx(expected, rel=1e-15)


def test_a_good_file_is_read_with_its_parts(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "my_plate+2.toml",
        '[scenario]\ndescription = "  dead zone  "\nmode_error = -0.5\n'
        "[scenario.nominal]\nplant = { d = 0.9 }\n\n[plant]\nd = 0.5\n",
    )
    spec = read_scenario(path)
    assert spec == ScenarioFile(
        name="my_plate+2",
        path=str(path),
        description="dead zone",  # stripped
        overrides={"plant": {"d": 0.5}},
        nominal={"plant": {"d": 0.9}},
        mode_error=-0.5,
        shipped=False,
    )
    assert isinstance(spec.mode_error, float)
    assert read_scenario(path, shipped=True).shipped is True
    spec = read_scenario(write(tmp_path, "int.toml", HEAD + "mode_error = 1\n"))
    assert spec.mode_error == 1.0 and isinstance(spec.mode_error, float)
    spec = read_scenario(write(tmp_path, "plain.toml", HEAD))
    assert (spec.mode_error, spec.nominal, spec.overrides) == (None, None, {})


@pytest.mark.parametrize("name", ["a b", "dot.ted", "é", "semi;colon"])
def test_a_name_outside_letters_digits_and_signs_is_refused(tmp_path: Path, name: str) -> None:
    path = write(tmp_path, f"{name}.toml", HEAD)
    assert refusal(path) == (
        f"scenario file {str(path)!r}: name {name!r} is invalid; allowed: letters, digits, _ + -"
    )


def test_a_file_without_a_scenario_table_is_refused(tmp_path: Path) -> None:
    for text in ('[surface]\nprofile = "sine"\n', 'scenario = "flat"\n'):
        path = write(tmp_path, "x.toml", text)
        assert refusal(path) == (
            f"scenario file {str(path)!r}: [scenario] table is missing; "
            "allowed: description = '...'"
        )


def test_an_unknown_scenario_key_is_refused_with_the_allowed_ones(tmp_path: Path) -> None:
    path = write(tmp_path, "x.toml", HEAD + "speed = 1\n")
    assert refusal(path) == (
        f"scenario file {str(path)!r}: unknown key scenario.speed; "
        "allowed: description, mode_error, nominal"
    )


@pytest.mark.parametrize(
    ("value", "shown"),
    [("''", "''"), ("'   '", "'   '"), ('"two\\nlines"', "'two\\nlines'"), ("3", "3"),
     ("['a']", "['a']")],
)  # fmt: skip
def test_a_description_that_is_not_one_line_of_text_is_refused(
    tmp_path: Path, value: str, shown: str
) -> None:
    path = write(tmp_path, "x.toml", f"[scenario]\ndescription = {value}\n")
    assert refusal(path) == (
        f"scenario file {str(path)!r}: scenario.description = {shown}; allowed: a one-line text"
    )
    path = write(tmp_path, "none.toml", "[scenario]\nmode_error = 0.1\n")
    assert refusal(path).endswith("scenario.description = None; allowed: a one-line text")


@pytest.mark.parametrize("value", ["-0.51", "1.01", "true", "'0.1'", "nan", "-inf", "[0.1]"])
def test_a_mode_error_outside_the_range_or_not_a_number_is_refused(
    tmp_path: Path, value: str
) -> None:
    path = write(tmp_path, "x.toml", HEAD + f"mode_error = {value}\n")
    message = refusal(path)
    assert message.startswith(f"scenario file {str(path)!r}: scenario.mode_error = ")
    assert message.endswith(" is out of range; allowed: -0.5 to 1")


@pytest.mark.parametrize("value", ["-0.5", "1.0", "0", "0.999"])
def test_a_mode_error_inside_the_range_is_taken(tmp_path: Path, value: str) -> None:
    spec = read_scenario(write(tmp_path, "x.toml", HEAD + f"mode_error = {value}\n"))
    assert spec.mode_error == float(value)


@pytest.mark.parametrize("value", ["1", "'plant'", "[1, 2]"])
def test_a_nominal_that_is_not_a_table_is_refused(tmp_path: Path, value: str) -> None:
    path = write(tmp_path, "x.toml", HEAD + f"nominal = {value}\n")
    message = refusal(path)
    assert message.startswith(f"scenario file {str(path)!r}: scenario.nominal = ")
    assert message.endswith("; allowed: a table of sections")


def test_a_bad_key_or_value_is_refused_when_the_file_is_read(tmp_path: Path) -> None:
    path = write(tmp_path, "x.toml", HEAD + "[plant]\nks_ms = -5\n")
    message = refusal(path)
    assert message.startswith(f"scenario file {str(path)!r}: ") and "plant.ks_ms = -5" in message
    path = write(tmp_path, "y.toml", HEAD + "[scenario.nominal]\nplant = { mass = 1 }\n")
    message = refusal(path)
    assert message.startswith(f"scenario file {str(path)!r}: ") and "plant.mass" in message


def spec_of(tmp_path: Path, text: str) -> ScenarioFile:
    return read_scenario(write(tmp_path, "s.toml", HEAD + text))


def test_the_mode_error_scales_the_plant_mode_and_not_the_model(tmp_path: Path) -> None:
    base = suite_base()
    s = build_scenario(spec_of(tmp_path, "mode_error = 0.5\n"), base)
    assert s.config.plant.ks_ms == pytest.approx(base.plant.ks_ms * 2.25, rel=1e-15)
    assert s.nominal == base  # the designs are made without it
    s = build_scenario(spec_of(tmp_path, "mode_error = 0.5\n[plant]\nd = 0.4\n"), base)
    assert s.nominal.plant.d == 0.4 and s.nominal.plant.ks_ms == base.plant.ks_ms


def test_without_nominal_or_mode_error_the_model_is_the_plant(tmp_path: Path) -> None:
    s = build_scenario(spec_of(tmp_path, "[plant]\nd = 0.4\n"), suite_base())
    assert s.config == s.nominal and s.config.plant.d == 0.4
    assert (s.name, s.description) == ("s", "a plate")


def test_a_step_scenario_scans_half_the_run_at_the_reference_speed(tmp_path: Path) -> None:
    base = suite_base().with_values("simulation", duration=12.0)
    s = build_scenario(spec_of(tmp_path, ""), base)
    assert s.distance == pytest.approx(base.reference.speed * 12.0 / 2)
    assert s.config.simulation.duration == 12.0


def test_a_raster_job_sizes_its_run_with_the_tail(tmp_path: Path) -> None:
    long_job = '[scan]\npattern = "raster"\nlines = 9\n'
    base = suite_base()
    s = build_scenario(spec_of(tmp_path, long_job), base)
    job = job_duration(s.config)
    tail = min(5.0 / base.plant.ct_mt, 20.0)
    assert job + tail > 30.0  # longer than the base's run
    assert s.config.simulation.duration == pytest.approx(job + tail)
    assert s.nominal.simulation.duration == s.config.simulation.duration
    assert s.distance is None
    short = build_scenario(spec_of(tmp_path, '[scan]\npattern = "raster"\nlines = 1\n'), base)
    assert job_duration(short.config) + tail < 30.0
    assert short.config.simulation.duration == short.nominal.simulation.duration == 30.0


def test_a_spec_that_does_not_fit_another_base_is_refused_naming_the_file(tmp_path: Path) -> None:
    spec = ScenarioFile("x", "/the/x.toml", "d", {"plant": {"mass": 1}}, None, None, False)
    with pytest.raises(ConfigError, match=r"^scenario file '/the/x.toml': .*plant\.mass"):
        build_scenario(spec, suite_base())
    spec = ScenarioFile("x", "/the/x.toml", "d", {"plant": {"ks_ms": -1.0}}, None, None, False)
    with pytest.raises(ConfigError, match=r"^scenario file '/the/x.toml': .*plant\.ks_ms"):
        build_scenario(spec, suite_base())


def test_user_files_follow_the_shipped_ones_by_name(tmp_path: Path) -> None:
    mine = tmp_path / "mine"
    for name in ("zeta", "Alpha", "beta", "_u"):
        write(mine, f"{name}.toml", HEAD)
    write(mine, "notes.txt", "not a scenario")
    specs = read_scenarios(mine)
    assert [s.name for s in specs] == [*SHIPPED, "Alpha", "_u", "beta", "zeta"]
    assert [s.shipped for s in specs] == [True] * 7 + [False] * 4
    assert [s.name for s in read_scenarios()] == SHIPPED


def test_a_folder_that_is_missing_a_file_or_empty_is_refused(tmp_path: Path) -> None:
    (tmp_path / "afile").write_text("x")
    for path in (tmp_path / "missing", tmp_path / "afile"):
        with pytest.raises(ConfigError) as info:
            read_scenarios(path)
        assert str(info.value) == (
            f"--scenarios {str(path)!r} is not a folder; allowed: a folder of *.toml"
        )
    (tmp_path / "empty").mkdir()
    write(tmp_path / "empty", "a.txt", HEAD)
    with pytest.raises(ConfigError) as info:
        read_scenarios(tmp_path / "empty")
    assert str(info.value) == (
        f"--scenarios {str(tmp_path / 'empty')!r} holds no *.toml file; allowed: NAME.toml files"
    )


def test_a_user_file_named_as_a_shipped_one_is_refused(tmp_path: Path) -> None:
    path = write(tmp_path, "rough.toml", HEAD)
    with pytest.raises(ConfigError) as info:
        read_scenarios(tmp_path)
    assert str(info.value) == (
        f"scenario file {str(path)!r}: name 'rough' is a shipped scenario; allowed: another name"
    )


def test_a_special_entry_is_refused_before_any_file_is_read(tmp_path: Path) -> None:
    write(tmp_path, "a_bad.toml", "[scenario\n")  # malformed, but sorted before the FIFO
    os.mkfifo(tmp_path / "b.toml")
    with pytest.raises(ConfigError) as info:
        read_scenarios(tmp_path)
    assert str(info.value) == (
        f"scenario file {str(tmp_path / 'b.toml')!r} is a FIFO (named pipe); allowed: a "
        "regular file (every *.toml of the folder is read)"
    )
    os.unlink(tmp_path / "b.toml")
    (tmp_path / "b.toml").symlink_to(tmp_path / "nowhere")
    with pytest.raises(ConfigError) as info:
        read_scenarios(tmp_path)
    assert str(info.value) == (
        f"scenario file {str(tmp_path / 'b.toml')!r} cannot be read: No such file or directory"
    )
    os.unlink(tmp_path / "b.toml")
    with socket.socket(socket.AF_UNIX) as server:
        server.bind(str(tmp_path / "b.toml"))
    with pytest.raises(ConfigError, match=r"b\.toml' is a socket; allowed: a regular file"):
        read_scenarios(tmp_path)


def test_load_suite_keeps_the_names_asked_for_in_suite_order(tmp_path: Path) -> None:
    write(tmp_path, "mine.toml", HEAD + "[plant]\nd = 0.3\n")
    chosen = load_suite(folder=tmp_path, only=["mine", "rough", "flat"])
    assert [s.name for s in chosen] == ["flat", "rough", "mine"]
    assert chosen[2].config.plant.d == 0.3
    base = suite_base().with_values("simulation", duration=40.0)
    (flat,) = load_suite(base, only=["flat"])
    assert flat.config == base  # the given base, not the default one
    assert [s.name for s in load_suite(only=[])] == SHIPPED  # nothing asked: all
    with pytest.raises(ParameterError) as info:
        load_suite(folder=tmp_path, only=["flat", "nope"])
    assert str(info.value) == (
        f"scenario 'nope' is unknown; allowed: {', '.join([*SHIPPED, 'mine'])}"
    )


def test_the_base_rig_goes_over_the_configuration_given() -> None:
    mine = PRESETS["mems"].with_values("plant", d=0.77)
    assert suite_base(mine).plant.d == 0.77
    assert suite_base().plant.d == PRESETS["mems"].plant.d


def test_any_positive_sample_rate_is_kept_even_below_1_hz() -> None:
    slow = PRESETS["paper"].with_values("controller", sample_rate=0.5)
    assert sampled_base(slow).controller.sample_rate == 0.5


def test_an_entry_that_cannot_be_looked_at_names_the_reason(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    write(tmp_path, "a.toml", HEAD)
    real_stat = os.stat

    def stat(path: object, *args: object, **kw: object) -> os.stat_result:
        if str(path).endswith("a.toml"):
            raise OSError  # no errno, no text
        return real_stat(path, *args, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(os, "stat", stat)
    with pytest.raises(ConfigError) as info:
        read_scenarios(tmp_path)
    assert str(info.value) == f"scenario file {str(tmp_path / 'a.toml')!r} cannot be read: OSError"

"""One core: every number of the design page equals what the command line prints for it.

The page's design is saved as the TOML ``simulate --config`` takes
(:func:`scanvib.ui.state.design_toml`); ``scanvib analyze`` and ``scanvib simulate``
are run on that file through :func:`scanvib.cli.main`, and their JSON is compared
with the page's numbers (:mod:`scanvib.ui.live`). Bad input gives the CLI's own line.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from scanvib.cli import main
from scanvib.config.sources import load_config, to_toml
from scanvib.errors import ConfigError, ParameterError
from scanvib.model.linear import closed_loop_model
from scanvib.ui import live
from scanvib.ui.state import (
    KINDS,
    MAX_UPLOAD_BYTES,
    Choice,
    compose,
    design_toml,
    error_line,
    rig_from_preset,
    rig_from_upload,
)

SHORT = {"duration": 3.0}  # 3 s scans (the metrics window starts at 1 s)


@pytest.fixture(scope="module")
def rig():
    return rig_from_preset("mems")


def _cli_json(argv: list[str], capsys) -> dict:
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def _saved(done, tmp_path: Path) -> str:
    path = tmp_path / "design.toml"
    path.write_text(design_toml(done), encoding="utf-8")
    return str(path)


def _same(a, b) -> None:
    """JSON value ``b`` (NaN/inf as null) against the page's ``a``, to the last bit."""
    if a is None or (isinstance(a, float) and not math.isfinite(a)):
        assert b is None or b == a or (isinstance(b, float) and math.isnan(b) and math.isnan(a))
    else:
        assert a == b


@pytest.mark.parametrize("beta", [60.0, 160.0, 300.0])
def test_paper_design_matches_analyze(rig, beta: float, tmp_path: Path, capsys) -> None:
    done = compose(rig, Choice.of(rig.config)._replace(beta=beta, **SHORT))
    path = _saved(done, tmp_path)
    assert load_config(path) == done.config  # the saved design loads back as it is
    cli = _cli_json(["analyze", "--config", path], capsys)
    page = live.live_analysis(done, cycle=None)
    for key in ("re", "im", "damping"):
        assert page.dominant[key] == cli["dominant_pole"][key]
    assert page.stable == (cli["stable"] and page.spectral_radius < 1.0)
    for key in ("phase_margin_deg", "gain_crossover_rad_s", "delay_margin_s", "gain_margin_db"):
        _same(page.margins[key], cli["margins"][key])
    assert page.limit_cycle is None
    cycle = live.limit_cycle(done)  # the background prediction: analyze's default orbit search
    for key in ("sustained", "frequency_hz", "amplitude_m_s", "method", "loop"):
        assert cycle[key] == cli["limit_cycle"][key]
    # Independent of both: the poles are the eigenvalues of the linearised closed loop.
    expected = np.sort_complex(np.linalg.eigvals(closed_loop_model(done.config).A))
    assert np.allclose(np.sort_complex(page.s_poles), expected, rtol=1e-9, atol=1e-9)


def test_rig_design_matches_analyze(rig, tmp_path: Path, capsys) -> None:
    done = compose(rig, Choice.of(rig.config)._replace(kind="rig", **SHORT))
    path = _saved(done, tmp_path)
    assert load_config(path) == done.config
    cli = _cli_json(["analyze", "--config", path], capsys)
    page = live.live_analysis(done, cycle=None)
    assert cli["kind"] == "rig"
    for key in ("re", "im", "damping"):
        assert page.dominant[key] == cli["dominant_pole"][key]
    assert page.spectral_radius == cli["sample_rate_rule"]["spectral_radius"]
    # the largest |z| drawn is the spectral radius printed
    assert np.max(np.abs(page.z_poles)) == pytest.approx(page.spectral_radius, rel=1e-12)
    for key in ("gain_margin_db", "phase_margin_deg", "delay_margin_s"):
        _same(page.margins[key], cli["margins"][key])
    assert page.stable == cli["stable"]


@pytest.mark.parametrize("kind", ["paper", "rig"])
def test_metrics_match_simulate(rig, kind: str, tmp_path: Path, capsys) -> None:
    done = compose(rig, Choice.of(rig.config)._replace(kind=kind, scenario="rough", **SHORT))
    path = _saved(done, tmp_path)
    assert main(["simulate", "--config", path]) == 0
    cli = json.loads(capsys.readouterr().out)
    passive = tmp_path / "passive.toml"
    passive.write_text(to_toml(done.passive), encoding="utf-8")
    assert main(["simulate", "--config", str(passive)]) == 0
    cli_passive = json.loads(capsys.readouterr().out)
    run = live.run_simulation(done)
    for key, _label in live.METRIC_ROWS:
        _same(run.design.metrics[key], cli[key])
        _same(run.passive.metrics[key], cli_passive[key])
    # the thinned curves are samples of the run: the last time is the run's end
    assert run.design.t[0] == 0.0 and run.design.t.size <= live.PLOT_POINTS


def test_scenario_duration_and_sensors_take_effect(rig) -> None:
    done = compose(rig, Choice.of(rig.config)._replace(scenario="seams", sensors="ideal",
                                                       duration="12"))  # fmt: skip
    assert done.config.simulation.duration == 12.0
    assert done.config.surface.profile != "none"  # the seams scenario's plate
    assert not done.config.sensors.enabled
    assert done.scenario.distance == pytest.approx(done.config.reference.speed * 12.0 / 2)


def test_compare_method_uses_the_compare_room(rig) -> None:
    done = compose(rig, Choice.of(rig.config)._replace(kind="pi_ei", **SHORT))
    assert done.cell is not None and done.cell.shaper is not None and not done.own
    page = live.live_analysis(done, cycle=None)
    assert page.dominant is None and page.z_poles is not None
    assert np.max(np.abs(page.z_poles)) == pytest.approx(page.spectral_radius, rel=1e-12)
    with pytest.raises(ParameterError, match="save design"):
        design_toml(done)
    assert set(KINDS) >= {"paper", "rig", "passive", "pi_ei"}


@pytest.mark.parametrize(
    ("change", "argv"),
    [
        ({"beta": -5.0}, ["--beta", "-5"]),
        ({"duration": "abc"}, ["--duration", "abc"]),
        ({"T": 0.0}, ["--T", "0"]),
    ],
)
def test_bad_values_give_the_cli_line(rig, change: dict, argv: list[str], capsys) -> None:
    with pytest.raises((ParameterError, ConfigError)) as caught:
        compose(rig, Choice.of(rig.config)._replace(**change))
    assert main(["simulate", "--preset", "mems", *argv]) == 2
    assert error_line(caught.value) == capsys.readouterr().err.strip()


def test_uploads_are_size_limited_and_parsed(tmp_path: Path, capsys) -> None:
    with pytest.raises(ConfigError, match="at most 256 kB"):
        rig_from_upload("big.toml", b"#" * (MAX_UPLOAD_BYTES + 1))
    text = b"[controller\nbeta = 1\n"
    with pytest.raises(ConfigError) as caught:
        rig_from_upload("bad.toml", text)
    (tmp_path / "bad.toml").write_bytes(text)
    assert main(["simulate", "--config", str(tmp_path / "bad.toml")]) == 2
    cli = capsys.readouterr().err.strip()
    assert error_line(caught.value) == cli.replace(str(tmp_path / "bad.toml"), "bad.toml")
    # executable-looking text is only ever TOML: a string value, refused by its field
    with pytest.raises(ParameterError, match=r"controller\.beta"):
        rig_from_upload("x.toml", b"[controller]\nbeta = \"__import__('os')\"\n")
    good = rig_from_upload("good.toml", b"[controller]\nbeta = 99.0\n")
    assert good.config.controller.beta == 99.0 and good.name == "file good.toml"


@pytest.mark.parametrize(
    ("client_name", "shown"),
    [("..", "upload.toml"), (".", "upload.toml"), ("", "upload.toml"), ("/", "upload.toml"),
     ("../../etc/passwd", "passwd"), ("C:\\Users\\me\\rig.toml", "rig.toml"),
     ("a\x1b[2J\r.toml", "a\\x1b[2J\\r.toml"), ("x" * 500, "x" * 80)],
)  # fmt: skip
def test_an_upload_is_named_by_the_server_never_a_path(client_name: str, shown: str) -> None:
    rig = rig_from_upload(client_name, b"[controller]\nbeta = 130.0\n")
    assert rig.name == f"file {shown}" and rig.config.controller.beta == 130.0
    with pytest.raises(ConfigError) as caught:
        rig_from_upload(client_name, b"[controller\n")
    assert str(caught.value).startswith(f"config file {shown!r} is malformed TOML")


@pytest.mark.parametrize(
    ("data", "why"),
    [(b"[plant]\nks_ms = " + b"[" * 3000 + b"]" * 3000, "nests values more than 32 deep"),
     (b"[controller]\nseed = " + b"7" * 5000, "holds an integer of more than 20 digits"),
     (b"[simulation]\nseed = " + b"9" * 30, "holds an integer of 30 digits"),
     (b"controller = 3\n", "the key controller outside a [section] table"),
     (b"[controller]\nbeta = 1\x00\n", "is a binary file"),
     (b"[controller]\nbeta = '\xff'\n", "is not UTF-8 text")],
)  # fmt: skip
def test_hostile_uploads_are_one_line_refusals(data: bytes, why: str) -> None:
    with pytest.raises(ConfigError) as caught:
        rig_from_upload("up.toml", data)
    message = str(caught.value)
    assert message.startswith("config file 'up.toml' ") and why in message
    assert "\n" not in message and len(message) < 300  # one line, never the content

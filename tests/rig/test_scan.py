"""Raster scan job: segments, command and the distance each pass travels."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scanvib.config.params import Config
from scanvib.discrete.shapers import Shaper
from scanvib.rig.scan import (
    command_spec,
    commands,
    job_duration,
    raster_segments,
    speed_command,
)


def raster(paper: Config, **scan: float) -> Config:
    sampled = paper.with_values("controller", sample_rate=1000.0)
    return sampled.with_values("scan", pattern="raster", **scan)


def test_segments_and_duration(paper: Config) -> None:
    config = raster(paper, lines=2, line_length=0.05, dwell=0.3, return_speed=0.1)
    segments = raster_segments(config)
    assert segments[:4] == [(1.0, 0.05), (0.3, 0.0), (0.5, -0.1), (0.3, 0.0)]
    assert len(segments) == 8
    assert job_duration(config) == pytest.approx(2 * 2.1)


def test_command_steps_and_stops(paper: Config) -> None:
    config = raster(paper, lines=1, line_length=0.05, dwell=0.5)
    command = speed_command(config, 1000.0, 4000)
    assert np.all(command[:1000] == 0.05)
    assert np.all(command[1000:1500] == 0.0)
    assert np.all(command[1500:2500] == -0.05)
    assert np.all(command[3000:] == 0.0)
    # Distance commanded per pass is the line length (sum of speed × period).
    assert np.sum(command[:1000]) / 1000.0 == pytest.approx(0.05)
    assert np.array_equal(speed_command(paper, 1000.0, 10), np.full(10, 0.05))


@pytest.mark.parametrize(
    "scan",
    [
        {"lines": 3, "line_length": 0.01, "dwell": 0.05, "return_speed": 0.1},
        {"lines": 2, "line_length": 0.0123, "dwell": 0.0},
        {"lines": 1, "line_length": 0.05, "dwell": 0.5},
    ],
)
def test_generated_command_equals_the_array_command(paper: Config, scan: dict) -> None:
    config = raster(paper, **scan)
    for rate in (1000.0, 777.0):
        n = int(job_duration(config) * rate) + 500  # past the end of the job
        expected = speed_command(config, rate, n)
        assert np.array_equal(commands(command_spec(config, rate), n), expected)


def test_step_command_and_given_command(paper: Config) -> None:
    config = paper.with_values("controller", sample_rate=1000.0)
    assert np.array_equal(commands(command_spec(config, 1000.0), 50), np.full(50, 0.05))
    given = np.sin(np.arange(40.0))
    assert np.array_equal(commands(command_spec(config, 1000.0, given=given), 40), given)


@settings(max_examples=40, deadline=None)
@given(
    times=st.lists(st.floats(0.0, 0.05), min_size=1, max_size=4),
    weights=st.lists(st.floats(0.05, 1.0), min_size=4, max_size=4),
)
def test_shaped_command_equals_shaper_apply(times: list, weights: list) -> None:
    """In-kernel shaping (taps over a ring of past samples) = the array convolution, bit for bit."""
    from scanvib.config.params import PRESETS

    t = np.sort(np.array([0.0, *times]))
    a = np.array(weights[: t.size] + [0.5] * max(0, t.size - 4))[: t.size]
    shaper = Shaper("test", a / a.sum(), t)
    config = PRESETS["mems"].with_values(
        "scan", pattern="raster", lines=2, line_length=0.01, dwell=0.02
    )
    rate, n = 1000.0, 1500
    expected = shaper.apply(speed_command(config, rate, n), 1.0 / rate, initial=0.0)
    spec = command_spec(config, rate, taps=shaper.taps(1.0 / rate))
    assert np.array_equal(commands(spec, n), expected)

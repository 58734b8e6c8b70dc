"""Raster scan job: segments, command and the distance each pass travels."""

from __future__ import annotations

import numpy as np
import pytest

from scanvib.config.params import Config
from scanvib.rig.scan import job_duration, raster_segments, speed_command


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

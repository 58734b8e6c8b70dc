"""The small parts of :mod:`scanvib.export.c` on their own (issue 23: survivors of the
mutation run of room ``export``): the sample-rate check, the vector scenario's rules,
the design id, the vectors file's header, the vectors' summary and the folder check."""

from __future__ import annotations

import math
import os
from dataclasses import fields, replace
from pathlib import Path

import numpy as np
import pytest

from scanvib.config.params import MEMS_SENSORS, PRESETS
from scanvib.discrete.sampled import design_discrete
from scanvib.errors import OutputError, ParameterError
from scanvib.export.c import (
    VECTOR_COLUMNS,
    VECTORS,
    Vectors,
    check_writable,
    design_id,
    export_c,
    vector_scenario,
    vectors_text,
)
from scanvib.version import __version__

BASE = PRESETS["paper"].with_values("controller", sample_rate=1000.0)
SPIKY = BASE.with_values("controller", spike_threshold=20.0)  # spike detection on


@pytest.mark.parametrize(
    ("value", "kind"),
    [(True, "invalid"), ("1000", "invalid"), (1j, "invalid"), (0.0, "out of range"),
     (-5, "out of range"), (math.nan, "out of range"), (math.inf, "out of range")],
)  # fmt: skip
def test_a_bad_sample_rate_is_refused_naming_the_field(
    tmp_path: Path, value: object, kind: str
) -> None:
    allowed = "a number > 0 Hz" if kind == "invalid" else "finite > 0 Hz"
    with pytest.raises(ParameterError) as info:
        export_c(BASE, tmp_path / "c", sample_rate=value)  # type: ignore[arg-type]
    assert str(info.value) == (f"controller.sample_rate = {value!r} is {kind}; allowed: {allowed}")
    assert list(tmp_path.iterdir()) == []


def test_a_rate_below_1_hz_is_judged_by_the_sample_rate_rule(tmp_path: Path) -> None:
    """Any finite rate > 0 passes the type check; the design's rule then refuses 0.75 Hz."""
    with pytest.raises(ParameterError) as info:
        export_c(BASE, tmp_path / "c", sample_rate=0.75)
    assert str(info.value).startswith("controller.sample_rate = 0.75 Hz is too low for the design")
    assert list(tmp_path.iterdir()) == []


def test_an_integer_rate_is_a_rate(tmp_path: Path) -> None:
    """An int is a Real: 1000 is accepted (and written as 1000 Hz) like 1000.0."""
    config = BASE.with_values("simulation", duration=0.3, window_start=0.1)
    _, v = export_c(config, tmp_path / "c", sample_rate=1000, compiler=None)
    assert v.config.controller.sample_rate == 1000.0


def test_the_vector_scenario_adds_sensors_plate_and_fault() -> None:
    config = SPIKY.with_values("sensors", seed=1234).with_values("controller", stuck_samples=5)
    config = (
        config.with_values("faults", signal="drive_acc")
        .with_values("simulation", duration=2.0)
        .with_values("faults", start=1.5, magnitude=1.0)
    )
    spike = config.controller.spike_threshold
    assert not config.sensors.enabled and config.surface.profile == "none"
    assert config.faults.kind == "none" and math.isfinite(spike)
    out = vector_scenario(config)
    want = replace(MEMS_SENSORS, drive_acc_rate=0.0, head_acc_rate=0.0,
                   drive_acc_range=math.inf, head_acc_range=math.inf, seed=1234)  # fmt: skip
    assert out.sensors == want
    assert out.controller == replace(config.controller, stuck_samples=0)
    assert out.surface.profile == "random"
    f = out.faults
    assert (f.kind, f.signal) == ("spike", "head_acc")
    assert f.start == 0.4 * 2.0  # min(1.5, 0.8)
    assert f.magnitude == 5.0 * spike  # max(1.0, 5 spike)
    # the design is that of the configuration
    assert design_id(design_discrete(out)) == design_id(design_discrete(config))


def test_the_vector_scenario_keeps_what_the_configuration_sets() -> None:
    config = (
        PRESETS["mems"].with_values("simulation", duration=2.0)
        .with_values("surface", profile="sine")
        .with_values("faults", kind="dropout", signal="drive_acc", start=0.3, magnitude=2.0)
    )  # fmt: skip
    assert config.sensors.enabled
    out = vector_scenario(config)
    assert out == config


def test_an_early_fault_start_and_a_large_magnitude_are_kept() -> None:
    config = SPIKY.with_values("simulation", duration=2.0).with_values(
        "faults", start=0.2, magnitude=1e6
    )
    f = vector_scenario(config).faults
    assert (f.kind, f.start, f.magnitude) == ("spike", 0.2, 1e6)


def test_without_spike_detection_the_vector_fault_is_a_nan() -> None:
    config = (
        BASE.with_values("controller", spike_threshold=math.inf)
        .with_values("faults", magnitude=3.0)
        .with_values("simulation", duration=2.0)
    )
    f = vector_scenario(config).faults
    assert (f.kind, f.signal, f.magnitude) == ("nan", "head_acc", 3.0)
    assert f.start == min(config.faults.start, 0.8)


def test_the_design_id_is_16_hex_digits_that_every_constant_changes() -> None:
    design = design_discrete(BASE)
    ident = design_id(design)
    assert len(ident) == 16 and int(ident, 16) >= 0
    assert design_id(design_discrete(BASE)) == ident  # a function of the design only
    changed = {
        "period": design.period * 2, "u_max": 3.0, "rate_max": 7.0, "spike": 9.0,
        "initial_u": 0.5, "anti_windup": not design.anti_windup, "stuck": 4, "recover": 3,
        "monitor": not design.monitor, "Ad": design.Ad * 1.001, "Bd": design.Bd * 1.001,
        "Cu": design.Cu * 1.001, "Du": design.Du + 1.0, "Fu": design.Fu + 1.0,
        "clip": np.array([1.0, 2.0]),
    }  # fmt: skip
    assert set(changed) == {f.name for f in fields(design)}
    idents = {name: design_id(replace(design, **{name: value})) for name, value in changed.items()}
    assert ident not in idents.values()
    assert len(set(idents.values())) == len(idents)


def vectors(n: int = 6) -> Vectors:
    data = np.zeros((n, len(VECTOR_COLUMNS)))
    data[:, 0] = np.arange(n) * 1e-3
    data[:, 1:5] = 0.1
    data[2, 2] = np.nan  # one sample with a missing input
    data[3, 3] = np.inf
    data[:, 5] = [0.5, -2.0, 2.0, 1.0, -2.0, 0.25][:n]
    data[[1, 2], 6] = 1.0
    data[[1, 2, 4], 7] = 1.0
    return Vectors(BASE, BASE, np.array([0.125, -0.375]), data, ())


def test_the_summary_counts_the_vectors() -> None:
    assert vectors().summary == {
        "samples": 6, "saturated": 3, "fault_flagged": 2, "offsets": [0.125, -0.375],
        "non_finite_inputs": 2, "peak_abs_u": 2.0,
    }  # fmt: skip


def test_the_vectors_file_starts_with_its_comment_lines() -> None:
    text = vectors_text(vectors(), "0123456789abcdef")
    lines = text.splitlines()
    assert lines[:4] == [
        f"# scanvib {__version__} export-c test vectors; replay: ./test_vectors {VECTORS}",
        "# design_id 0123456789abcdef",
        "# offsets drive_acc=0.125 head_acc=-0.375",
        "# u: Python's output; fault: fallback active after the step; saturated: |u| = u_max",
    ]
    assert lines[4] == ",".join(VECTOR_COLUMNS)
    assert len(lines) == 4 + 1 + 6
    assert float(lines[5].split(",")[5]) == 0.5


def test_offsets_are_written_to_17_digits() -> None:
    v = replace(vectors(), offsets=np.array([0.1, 1 / 3]))
    line = vectors_text(v, "x").splitlines()[2]
    assert line == f"# offsets drive_acc={0.1:.17g} head_acc={1 / 3:.17g}"
    assert float(line.split("head_acc=")[1]) == 1 / 3


def test_a_folder_that_can_be_made_is_writable_and_nothing_is_made(tmp_path: Path) -> None:
    check_writable(tmp_path / "a" / "b" / "c")
    check_writable(tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_a_file_in_the_way_is_named(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("x")
    target = tmp_path / "file" / "sub"
    with pytest.raises(OutputError) as info:
        check_writable(target)
    assert str(info.value) == (
        f"output folder {str(target)!r} is not writable: {str(tmp_path / 'file')!r} is not a folder"
    )


def test_a_folder_without_write_or_search_permission_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """os.access decides (root passes every permission bit, so it is asked directly)."""
    asked: list[tuple[str, int]] = []

    def access(path: object, mode: int) -> bool:
        asked.append((str(path), mode))
        return False

    monkeypatch.setattr(os, "access", access)
    target = tmp_path / "new"
    with pytest.raises(OutputError) as info:
        check_writable(target)
    assert str(info.value) == f"output folder {str(target)!r} is not writable: permission denied"
    assert asked == [(str(tmp_path), os.W_OK | os.X_OK)]

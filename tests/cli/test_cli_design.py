"""``scanvib design``: a complete configuration that runs, and one-line refusals."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cli_run import run
from scanvib.config.sources import load_config
from scanvib.discrete.sampled import design_discrete
from scanvib.suite import suite_base
from scanvib.tuning.design import design_config

NEEDS_SAMPLED = "needs a sampled controller"


def test_design_writes_a_configuration_that_loads_back_to_the_design(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = tmp_path / "design.toml"
    code, stdout, err = run(capsys, "design", "--out", str(out))
    assert code == 0 and err == ""
    summary = json.loads(stdout)
    loaded = load_config(out)
    expected = design_config(suite_base())
    assert loaded == expected
    assert summary["damping"] == expected.design.damping and summary["spectral_radius"] < 1
    # The written rig runs as `scanvib simulate --config` would: the same discrete design.
    d, e = design_discrete(loaded), design_discrete(expected)
    assert np.array_equal(d.Ad, e.Ad) and np.array_equal(d.Cu, e.Cu)
    text = out.read_text()
    assert text.startswith("# scanvib ") and 'kind = "rig"' in text


@pytest.mark.parametrize(
    ("flags", "starts"),
    [
        (["--alpha", "5"], "controller.alpha = 5 has no effect while controller.kind = 'rig'"),
        (["--controller", "paper"], "controller.kind = 'paper' has no effect here"),
        (["--set", "design.damping=1"], "design.damping = 1 has no effect here"),
        (["--set", "controller.sample_rate=30"], "controller.sample_rate = 30 Hz is too low"),
        (["--set", "actuator.u_max=0.01"], "actuator.u_max = 0.01 is out of range for the scan"),
        (
            ["--set", "controller.sample_rate=0"],
            "sensors.enabled = True needs a sampled controller",
        ),
    ],
)
def test_design_refuses_in_one_line_and_writes_nothing(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, flags: list[str], starts: str
) -> None:
    out = tmp_path / "design.toml"
    code, stdout, err = run(capsys, "design", "--out", str(out), *flags)
    assert code == 2 and stdout == ""
    assert err.startswith(f"scanvib: error: {starts}") and err.count("\n") == 1
    assert not out.exists()

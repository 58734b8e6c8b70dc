"""The rig controller's linear analysis: its loop gain closes to the loop, margins by residual."""

from __future__ import annotations

import json
import math
from pathlib import Path

import control
import numpy as np
import pytest

from cli_run import run
from scanvib.analysis.rig_analysis import analyze_rig, loop_gain
from scanvib.discrete.rig_design import loop_matrix, rig_matrices
from scanvib.errors import ParameterError
from scanvib.suite import suite_base
from scanvib.tuning.design import design_config

RIG = design_config(suite_base())


def test_the_loop_gain_closes_to_the_loop_matrix() -> None:
    # u = K m with L = −K P: the closed loop is feedback(P, K, sign=+1); its poles are the
    # eigenvalues of loop_matrix (an independent assembly of the same blocks).
    closed = control.feedback(1, loop_gain(RIG), sign=-1)
    ours = np.sort_complex(np.linalg.eigvals(loop_matrix(RIG, rig_matrices(RIG))))
    theirs = np.sort_complex(control.poles(closed))
    # feedback(1, L) keeps every state of L; those are the loop's states.
    assert ours.size == theirs.size and np.allclose(ours, theirs, rtol=1e-7, atol=1e-7)


def test_margins_satisfy_their_definitions() -> None:
    a = analyze_rig(RIG)
    m = a.margins
    w = m["gain_crossover_rad_s"]
    L = complex(loop_gain(RIG)(1j * w))
    assert abs(L) == pytest.approx(1.0, rel=1e-6)
    # Phase margin: the phase of L at crossover, measured from −180°.
    phase = math.degrees(np.angle(L)) % 360.0
    assert (phase - 180.0) == pytest.approx(m["phase_margin_deg"], abs=1e-4)
    assert m["delay_margin_s"] == pytest.approx(math.radians(m["phase_margin_deg"]) / w)
    assert a.stable and a.to_dict()["max_real_part"] < 0


def test_the_free_head_has_the_two_marginal_poles() -> None:
    free = np.array([p.value for p in analyze_rig(RIG).free_poles])
    assert (np.abs(free) < 1e-6).sum() == 2


def test_refuses_another_kind() -> None:
    with pytest.raises(ParameterError, match=r"controller\.kind = 'paper' is not the rig"):
        analyze_rig(suite_base())


def test_cli_analyze_takes_the_design_and_refuses_eq17_flags(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    design = tmp_path / "design.toml"
    assert run(capsys, "design", "--out", str(design))[0] == 0
    code, out, err = run(capsys, "analyze", "--config", str(design), "--out", str(tmp_path / "a"))
    assert code == 0 and err == "" and out.startswith("stable: True")
    info = json.loads((tmp_path / "a" / "analysis.json").read_text())
    assert info["kind"] == "rig" and info["sample_rate_rule"]["spectral_radius"] < 1
    assert (tmp_path / "a" / "analysis.md").read_text().startswith("# Linear analysis of the rig")
    for flag in (["--beta-range", "1:10"], ["--limit-cycle", "off"], ["--q-z", "2"]):
        code, out, err = run(capsys, "analyze", "--config", str(design), *flag)
        assert code == 2 and out == "" and err.count("\n") == 1
        assert f"{flag[0]} has no effect while controller.kind = 'rig'" in err

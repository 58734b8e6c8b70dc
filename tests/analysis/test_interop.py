"""python-control interop: its poles and margins against ours."""

from __future__ import annotations

import control
import numpy as np
import pytest

from scanvib.analysis.interop import as_statespace, to_statespace
from scanvib.analysis.stability import stability_margins
from scanvib.config.params import Config
from scanvib.errors import ParameterError
from scanvib.model.linear import loop_gain_model, model

DESIGNS = [Config(), Config().with_values("controller", alpha=500.0, feedforward=True)]


@pytest.mark.parametrize("config", DESIGNS)
@pytest.mark.parametrize("which", ["closed", "plant", "controller"])
def test_python_control_poles_equal_ours(config: Config, which: str) -> None:
    sys = to_statespace(config, which)
    assert isinstance(sys, control.StateSpace)
    ours = model(config, which)
    assert list(sys.input_labels) == list(ours.inputs)
    assert list(sys.output_labels) == list(ours.outputs)
    np.testing.assert_allclose(
        np.sort_complex(sys.poles()), np.sort_complex(ours.poles()), rtol=1e-10
    )
    # The DC gain of python-control's object is that of our matrices.
    if which != "closed" or config.controller.kind == "paper":
        w = np.array([3.0])
        i, j = len(ours.outputs) - 1, 0
        ref = ours.frequency_response(w, ours.outputs[i], ours.inputs[j])[0]
        assert complex(sys(1j * w[0])[i, j]) == pytest.approx(ref, rel=1e-10)


@pytest.mark.parametrize("config", DESIGNS)
def test_python_control_margins_equal_ours(config: Config) -> None:
    gm, pm, _sm, wpc, wgc, _ws = control.stability_margins(to_statespace(config, "loop"))
    ours = stability_margins(config)
    assert ours.phase_margin == pytest.approx(pm, rel=1e-8)
    assert ours.gain_crossover == pytest.approx(wgc, rel=1e-8)
    if np.isfinite(gm):
        assert ours.gain_margin == pytest.approx(gm, rel=1e-8)
        assert ours.phase_crossover == pytest.approx(wpc, rel=1e-8)
    else:
        assert ours.gain_margin == np.inf


def test_the_loop_keeps_its_signal_names_and_matrices() -> None:
    lg = loop_gain_model(Config())
    sys = to_statespace(Config(), "loop")
    assert sys.name == "scanvib_loop"
    assert list(sys.state_labels) == list(lg.states)
    assert (list(sys.input_labels), list(sys.output_labels)) == (["u_injected"], ["loop_return"])
    for ours, theirs in ((lg.A, sys.A), (lg.B, sys.B), (lg.C, sys.C), (lg.D, sys.D)):
        np.testing.assert_array_equal(np.asarray(theirs), ours)
    assert as_statespace(lg).name != sys.name  # unnamed: python-control numbers it


def test_unknown_models_are_refused_naming_the_allowed_ones() -> None:
    with pytest.raises(ParameterError, match=r"which = 'open'.*closed, plant, controller, loop"):
        to_statespace(Config(), "open")
    with pytest.raises(ParameterError, match="passive"):
        to_statespace(Config().with_values("controller", kind="passive"), "loop")

"""A saturation no sampled run can reach (issue 23, class 12): ``actuator.u_max = 1e30``.

``simulate`` ran it (the clip never acts) while ``export-c`` diverged scaling
its test run up to reach it. One rule now refuses a ``u_max`` above the
largest input a run can hold for a sample without the drive leaving the
divergence bound (:func:`scanvib.sim.preflight.saturation_limit`), in both;
the export also refuses a ``u_max`` its scaled test run cannot reach.
"""

from __future__ import annotations

import pytest

from scanvib.config.params import PRESETS
from scanvib.errors import RunRefusedError, SimulationError
from scanvib.sim.preflight import saturation_limit, saturation_refusal
from scanvib.sim.simulate import simulate
from test_hostile import Cli, cli, refused  # noqa: F401 (cli: the in-process runner's fixture)

MEMS = PRESETS["mems"]
PERIOD = 1.0 / MEMS.controller.sample_rate


@pytest.mark.parametrize(("factor", "first_sample_survives"), [(0.45, True), (0.55, False)])
def test_the_limit_is_where_one_held_sample_leaves_the_bound(
    factor: float, first_sample_survives: bool
) -> None:
    """From rest, an input held at |u| = U ends the first sample at v = b·U·g(h): past the
    bound B once U > limit/2 (limit = 2B/(b·g), the worst start v(0) = -B needing all of it).

    Checked on the simulator itself: a passive run holding U from t = 0 (no clip) with a
    bound of 1 diverges in its first sample exactly when U is above half the limit.
    """
    bounded = MEMS.with_values("simulation", divergence_bound=1.0, duration=1.5,
                               window_start=0.5)  # fmt: skip
    held = factor * saturation_limit(bounded, PERIOD)
    run = bounded.with_values("controller", kind="passive", passive_input=held)
    with pytest.raises(SimulationError) as diverged:
        simulate(run)  # it diverges in any case: the input stays on
    assert (diverged.value.time >= PERIOD - 1e-12) == first_sample_survives, diverged.value


def test_a_u_max_over_the_limit_is_refused_and_one_under_it_is_not() -> None:
    limit = saturation_limit(MEMS, PERIOD)
    assert saturation_refusal(MEMS.with_values("actuator", u_max=limit), PERIOD) is None
    assert saturation_refusal(MEMS.with_values("actuator", u_max=float("inf")), PERIOD) is None
    refusal = saturation_refusal(MEMS.with_values("actuator", u_max=limit * 1.01), PERIOD)
    assert isinstance(refusal, RunRefusedError) and refusal.exit_status == 2
    assert str(refusal).startswith("actuator.u_max = ") and f"<= {limit:g}" in str(refusal)


def test_simulate_and_export_c_refuse_the_same_unreachable_u_max(cli: Cli) -> None:  # noqa: F811
    """The issue's reproduction: both commands, one line naming actuator.u_max, nothing
    written, the same limit named."""
    limit = f"<= {saturation_limit(MEMS, PERIOD):g}"
    sim = refused(cli, "simulate", "--preset", "mems", "--set", "actuator.u_max=1e30",
                  "--out", "run.csv", fields=("actuator.u_max = 1e+30", limit))  # fmt: skip
    export = refused(cli, "export-c", "--set", "actuator.u_max=1e30", "--out", "ctrl",
                     fields=("actuator.u_max = 1e+30", limit))  # fmt: skip
    assert sim.message == export.message


def test_export_c_refuses_a_u_max_its_test_run_cannot_be_scaled_to(cli: Cli) -> None:  # noqa: F811
    """Under the limit of any run, but beyond what the scaled test run can reach without
    diverging: refused by name (exit 2), not a divergence (exit 3)."""
    res = refused(cli, "export-c", "--set", "actuator.u_max=1e9", "--out", "ctrl",
                  fields=("actuator.u_max = 1e+09", "test run", "allowed"))  # fmt: skip
    assert "inf" in res.message

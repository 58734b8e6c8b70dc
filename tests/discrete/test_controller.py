"""The compiled controller step on its records: the fault monitor and the Controller object."""

from __future__ import annotations

import numpy as np
import pytest

from scanvib.config.params import PRESETS
from scanvib.discrete.controller import Controller, controller_step, new_state
from scanvib.discrete.sampled import design
from scanvib.errors import ParameterError


def test_a_reading_repeated_stuck_times_starts_the_fallback() -> None:
    ctrl = Controller(design(PRESETS["paper"], 1000.0, stuck=5, spike=10.0))
    faults = [
        (ctrl.step(0.0, 0.25, 0.1 * (-1) ** k, 0.05), ctrl.fault)[1] for k in range(8)
    ]  # fmt: skip
    # The drive accelerometer reads 0.25 from the first sample: the sixth equal
    # reading is its fifth repeat.
    assert faults == [False] * 5 + [True] * 3


def test_readings_at_the_clip_level_never_count_as_stuck() -> None:
    clip = np.array([0.25, np.inf])
    ctrl = Controller(design(PRESETS["paper"], 1000.0, stuck=5, spike=10.0, clip=clip))
    for k in range(50):
        ctrl.step(0.0, 0.25, 0.1 * (-1) ** k, 0.05)
        assert not ctrl.fault, k


def test_the_kernel_on_its_records_is_the_controller_object() -> None:
    d = design(PRESETS["mems"], 1000.0, spike=10.0, stuck=25, u_max=0.5)
    rng = np.random.default_rng(11)
    readings = rng.normal(scale=0.2, size=(400, 3))
    readings[:, 0] = 1e-3 * np.arange(400)  # the encoder: a smooth speed
    readings[100:110, 2] = np.nan  # a dropout: the fallback acts
    ctrl, state, rec = Controller(d), new_state(d), d.record()
    u = d.initial_u
    flags = []
    for k, (vel, acc, head) in enumerate(readings):
        command = 0.05 if k > 3 else 0.0
        expected = ctrl.step(vel, acc, head, command)
        u = controller_step(rec, state, np.array([vel, acc, head, command]), u)
        assert u == expected and state.c.tobytes() == ctrl.state.tobytes(), k
        flags.append(bool(state.health[0]["fault"]))
        assert flags[-1] == ctrl.fault
    assert any(flags) and not flags[-1]


def test_reset_clears_the_monitor_and_keeps_the_offsets() -> None:
    d = design(PRESETS["paper"], 1000.0, spike=10.0, stuck=3)
    ctrl, fresh = Controller(d), Controller(d)
    for c in (ctrl, fresh):
        c.calibrate([0.1, 0.3], [0.0, 0.2])
    for _ in range(5):
        ctrl.step(0.0, 0.0, 0.0, float("nan"))
    assert ctrl.fault
    ctrl.reset()
    assert not ctrl.fault and ctrl.offsets.tolist() == [0.2, 0.1]
    steps = [(1e-3 * k, 0.5, 0.4, 0.05) for k in range(30)]
    assert [ctrl.step(*m) for m in steps] == [fresh.step(*m) for m in steps]
    assert ctrl.state.tobytes() == fresh.state.tobytes()


def test_run_and_trace_are_step_by_step_bit_for_bit() -> None:
    d = design(PRESETS["mems"], 1000.0, spike=10.0, stuck=25, u_max=0.5, rate_max=200.0)
    rng = np.random.default_rng(5)
    m = np.column_stack([1e-3 * np.arange(300), rng.normal(scale=0.2, size=(300, 2)),
                         np.full(300, 0.05)])  # fmt: skip
    m[50:60, 1] = np.nan  # a dropout: the fallback acts
    m[120, 3] = np.nan  # a lost command holds the last one
    by_step, whole = Controller(d), Controller(d)
    for c in (by_step, whole):
        c.calibrate([0.01, 0.03], [-0.02, 0.0])
    states, us, faults = [], [], []
    for row in m:
        states.append(by_step.state.copy())
        us.append(by_step.step(*row))
        faults.append(by_step.fault)
    head = whole.trace(m[:200])
    tail = whole.run(m[200:])  # a second call carries the state, the monitor and u on
    assert np.concatenate([head.u, tail]).tobytes() == np.array(us).tobytes()
    assert head.c.tobytes() == np.array(states[:200]).tobytes()
    assert head.fault.tolist() == faults[:200] and any(faults)
    assert whole.state.tobytes() == by_step.state.tobytes() and whole.u == by_step.u
    assert whole.fault == by_step.fault
    assert whole.run(np.zeros((0, 4))).shape == (0,)


def test_run_refuses_readings_of_the_wrong_shape() -> None:
    ctrl = Controller(design(PRESETS["mems"], 1000.0))
    with pytest.raises(ParameterError, match=r"m has shape \(3,\); allowed: \(n, 4\)"):
        ctrl.run(np.zeros(3))


def test_a_copied_or_pickled_controller_steps_on_from_the_same_state() -> None:
    import copy
    import pickle

    ctrl = Controller(design(PRESETS["mems"], 1000.0, spike=10.0, stuck=25))
    for k in range(20):
        ctrl.step(1e-3 * k, 0.1, -0.1, 0.05)
    twins = [pickle.loads(pickle.dumps(ctrl)), copy.deepcopy(ctrl)]
    steps = [(1e-3 * k, 0.2, 0.1, 0.05) for k in range(20, 40)]
    expected = [ctrl.step(*m) for m in steps]
    for twin in twins:
        assert [twin.step(*m) for m in steps] == expected
        assert twin.state.tobytes() == ctrl.state.tobytes() and twin.state is not ctrl.state

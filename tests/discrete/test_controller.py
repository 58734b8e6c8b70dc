"""The compiled controller step on its records: the fault monitor and the Controller object."""

from __future__ import annotations

import numpy as np

from scanvib.config.params import PRESETS
from scanvib.discrete.controller import Controller, controller_step, new_state
from scanvib.discrete.sampled import design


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

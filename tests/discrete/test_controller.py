"""The compiled controller step on its records: the fault monitor and the Controller object."""

from __future__ import annotations

import numpy as np
import pytest

from scanvib.config.params import PRESETS
from scanvib.discrete.controller import (
    Controller,
    Trace,
    controller_run,
    controller_step,
    new_state,
    reset_state,
)
from scanvib.discrete.sampled import (
    CATD,
    CU,
    CVTD,
    M_CMD,
    N_CTRL,
    N_MEAS,
    DesignRecord,
    DiscreteDesign,
    design,
)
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


def test_trace_keeps_states_only_when_asked_and_flags_as_booleans() -> None:
    ctrl = Controller(design(PRESETS["mems"], 1000.0, spike=10.0))
    m = np.tile([0.0, 0.0, 0.0, 0.05], (5, 1))
    kept, bare = ctrl.trace(m), ctrl.trace(m, states=False)
    assert kept.c.shape == (5, N_CTRL) and bare.c.shape == (0, N_CTRL)
    assert kept.fault.dtype == np.bool_ and bare.fault.dtype == np.bool_


def test_a_missing_reading_given_as_none_is_a_nan() -> None:
    """A logger's missing sample (None) is NaN: ignored by calibrate, a fault to the monitor."""
    d = design(PRESETS["mems"], 1000.0, spike=10.0)
    with_none, with_nan = Controller(d), Controller(d)
    with_none.calibrate(drive_acc=[0.01, None, 0.03], head_acc=[None, -0.02])
    with_nan.calibrate(drive_acc=[0.01, np.nan, 0.03], head_acc=[np.nan, -0.02])
    assert with_none.offsets.tolist() == pytest.approx([0.02, -0.02], abs=1e-15)
    assert with_none.offsets.tolist() == with_nan.offsets.tolist()
    rows = [[0.0, 0.0, 0.0, 0.05], [0.0, None, 0.0, 0.05], [0.0, 0.0, 0.0, 0.05]]
    nan_rows = [[np.nan if v is None else v for v in row] for row in rows]
    u_none, u_nan = with_none.trace(rows), with_nan.trace(nan_rows)
    assert u_none.fault.tolist() == u_nan.fault.tolist() == [False, True, True]
    assert u_none.u.tolist() == u_nan.u.tolist()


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


# ------------------------------------------ the kernel on hand-made designs (no numba needed)


def toy(**fields: object) -> DesignRecord:
    """A design record with distinct random matrices, no limits, no fault checks unless asked."""
    r = np.random.default_rng(3)
    base = DiscreteDesign(
        Ad=np.eye(N_CTRL) + 0.1 * r.normal(size=(N_CTRL, N_CTRL)),
        Bd=r.normal(size=(N_CTRL, N_MEAS)),
        Cu=r.normal(size=N_CTRL),
        Du=r.normal(size=N_MEAS),
        Fu=r.normal(size=N_CTRL),
        period=0.01,
    ).record()
    return base._replace(**fields)


def corrected(m: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """The readings the law sees: accelerometer offsets removed."""
    return m - np.array([0.0, offsets[0], offsets[1], 0.0])


def test_a_healthy_step_is_the_linear_update_of_the_design() -> None:
    d = toy()
    state = new_state(d)
    state.offsets[:] = [0.3, -0.2]
    r = np.random.default_rng(8)
    for _ in range(5):
        c0, m = state.c.copy(), r.normal(size=N_MEAS)
        mc = corrected(m, state.offsets)
        u = controller_step(d, state, m, 0.0)
        assert u == pytest.approx(d.Cu @ c0 + d.Du @ mc, rel=1e-13)
        np.testing.assert_allclose(state.c, d.Ad @ c0 + d.Bd @ mc, rtol=1e-13, atol=1e-15)
        assert not state.health[0]["fault"]


def test_saturation_rate_limit_and_anti_windup() -> None:
    e_u = np.eye(N_CTRL)[CU]
    d = toy(Ad=np.eye(N_CTRL), Bd=np.zeros((N_CTRL, N_MEAS)), Cu=e_u, Du=np.zeros(N_MEAS),
            u_max=0.5)  # fmt: skip
    m = np.zeros(N_MEAS)
    for sign in (1.0, -1.0):
        state = new_state(d)
        state.c[CU] = 2.0 * sign
        assert controller_step(d, state, m, 0.0) == 0.5 * sign
        assert state.c[CU] == 0.5 * sign  # back-calculated: the law's output is u
        free = new_state(d._replace(anti_windup=False))
        free.c[CU] = 2.0 * sign
        assert controller_step(d._replace(anti_windup=False), free, m, 0.0) == 0.5 * sign
        assert free.c[CU] == 2.0 * sign  # without anti-windup the state winds up
    limited = d._replace(u_max=np.inf, rate_max=10.0)  # |Δu| ≤ 10 · 0.01 = 0.1
    for u_c, u_prev, expected in [(1.0, 0.2, 0.3), (-1.0, 0.2, 0.1), (0.25, 0.2, 0.25)]:
        state = new_state(limited)
        state.c[CU] = u_c
        assert controller_step(limited, state, m, u_prev) == pytest.approx(expected, rel=1e-15)


def test_a_fault_holds_the_estimator_and_runs_only_the_reference() -> None:
    d = toy(recover=3)
    state = new_state(d)
    r = np.random.default_rng(9)
    state.c[:] = r.normal(size=N_CTRL)
    good = np.array([0.01, 0.2, -0.1, 0.05])
    controller_step(d, state, good, 0.0)  # a healthy sample: the last good readings
    c0 = state.c.copy()
    u = controller_step(d, state, np.array([np.nan, 0.2, -0.1, 0.05]), 0.0)
    assert state.health[0]["fault"]
    assert u == pytest.approx(d.Fu @ c0, rel=1e-13)  # the fallback output
    law = d.Cu @ c0 + d.Du @ good
    held = c0.copy()
    held[CU] += u - law  # u_c moved so that the law's output equals u
    for i in range(N_CTRL):
        if i in (CVTD, CATD):  # the reference runs on the command alone
            expected = d.Ad[i] @ held + d.Bd[i, M_CMD] * 0.05
            assert state.c[i] == pytest.approx(expected, rel=1e-13), i
        else:
            assert state.c[i] == held[i], i


def test_the_fallback_ends_after_recover_healthy_samples() -> None:
    d = toy(recover=3)
    state = new_state(d)
    readings = [np.array([np.nan, 0.0, 0.0, 0.05])] + [np.array([0.0, 0.1, 0.1, 0.05])] * 4
    faults = []
    for m in readings:
        controller_step(d, state, m, 0.0)
        faults.append(bool(state.health[0]["fault"]))
    assert faults == [True, True, True, False, False]


def test_spikes_are_jumps_beyond_the_threshold_from_the_last_good_reading() -> None:
    d = toy(spike=1.0)  # h = 0.01: the velocity may move 0.01 m/s per sample
    for m, bad in [
        ([0.0, 1.0, 0.0, 0.05], False),  # exactly at the threshold
        ([0.0, 1.01, 0.0, 0.05], True),
        ([0.0, 0.0, -1.01, 0.05], True),
        ([0.0099, 0.0, 0.0, 0.05], False),
        ([0.01, 0.0, 0.0, 0.05], False),  # exactly the reach spike·h
        ([0.0101, 0.0, 0.0, 0.05], True),
        ([-0.0101, 0.0, 0.0, 0.05], True),
    ]:
        state = new_state(d)
        controller_step(d, state, np.zeros(N_MEAS), 0.0)  # last good: all zero
        controller_step(d, state, np.array(m), 0.0)
        assert bool(state.health[0]["fault"]) == bad, m
    # The velocity's reach grows with the bad samples in a row: 2 · 0.01 after one.
    state = new_state(d)
    controller_step(d, state, np.zeros(N_MEAS), 0.0)
    controller_step(d, state, np.array([0.0, np.nan, 0.0, 0.05]), 0.0)
    assert state.health[0]["bad"] == 1
    controller_step(d, state, np.array([0.015, 0.0, 0.0, 0.05]), 0.0)
    assert state.health[0]["bad"] == 0 and state.health[0]["ok"] == 1
    # The first sample has nothing to jump from: a standing offset is no spike.
    first = new_state(d)
    controller_step(d, first, np.array([0.5, 3.0, -3.0, 0.05]), 0.0)
    assert not first.health[0]["fault"]
    assert first.health[0]["good"].tolist() == [0.5, 3.0, -3.0]


def test_stuck_readings_start_the_fallback_unless_clipped() -> None:
    for channel in (1, 2):
        d = toy(stuck=5, spike=10.0)
        state = new_state(d)
        faults = []
        for k in range(8):
            m = np.array([0.0, 0.1 * (-1) ** k, 0.1 * (-1) ** k, 0.05])
            m[channel] = 0.25  # from the first sample: the sixth equal reading is its fifth repeat
            controller_step(d, state, m, 0.0)
            faults.append(bool(state.health[0]["fault"]))
        assert faults == [False] * 5 + [True] * 3, channel
        clip = np.full(2, np.inf)
        clip[channel - 1] = 0.25
        clipped = d._replace(clip=clip)
        state = new_state(clipped)
        for k in range(8):
            m = np.array([0.0, 0.1 * (-1) ** k, 0.1 * (-1) ** k, 0.05])
            m[channel] = 0.25
            controller_step(clipped, state, m, 0.0)
            assert not state.health[0]["fault"], (channel, k)
    off = toy(stuck=0)
    state = new_state(off)
    for _ in range(30):
        controller_step(off, state, np.array([0.0, 0.25, 0.25, 0.05]), 0.0)
    assert not state.health[0]["fault"]


def test_a_lost_command_is_a_fault_and_the_last_command_stands_in() -> None:
    e = np.eye(N_CTRL)
    Bd = np.zeros((N_CTRL, N_MEAS))
    Bd[CVTD, M_CMD] = 1.0  # v_td[k+1] = the command: shows which command was used
    d = toy(Ad=np.zeros((N_CTRL, N_CTRL)), Bd=Bd, Cu=e[CU], Du=np.zeros(N_MEAS))
    state = new_state(d)
    controller_step(d, state, np.array([0.0, 0.0, 0.0, 0.07]), 0.0)
    assert state.c[CVTD] == 0.07
    controller_step(d, state, np.array([0.0, 0.0, 0.0, np.nan]), 0.0)
    assert state.c[CVTD] == 0.07 and state.health[0]["fault"]
    assert state.health[0]["cmd"] == 0.07


def test_an_unmonitored_design_reads_bad_samples_as_zero() -> None:
    d = toy(monitor=False, Ad=np.zeros((N_CTRL, N_CTRL)))
    state = new_state(d)
    m = np.array([np.nan, np.inf, 0.3, 0.05])
    u = controller_step(d, state, m, 0.0)
    mc = np.array([0.0, 0.0, 0.3, 0.05])
    assert not state.health[0]["fault"] and np.isfinite(u)
    assert u == pytest.approx(d.Du @ mc, rel=1e-13)
    np.testing.assert_allclose(state.c, d.Bd @ mc, rtol=1e-13)


def test_run_records_the_state_before_and_the_fault_after_each_sample() -> None:
    d = toy(recover=2, u_max=0.4, rate_max=30.0)
    r = np.random.default_rng(12)
    m = r.normal(scale=0.1, size=(12, N_MEAS))
    m[4, 1] = np.nan
    by_step, whole = new_state(d), new_state(d)
    states, us, faults, u = [], [], [], 0.1
    for row in m:
        states.append(by_step.c.copy())
        u = controller_step(d, by_step, row, u)
        us.append(u)
        faults.append(bool(by_step.health[0]["fault"]))
    trace = Trace(np.zeros(12), np.zeros((12, N_CTRL)), np.zeros(12, np.bool_))
    last = controller_run(d, whole, np.ascontiguousarray(m), 0.1, trace)
    assert last == us[-1] and trace.u.tolist() == us
    assert trace.c.tolist() == np.array(states).tolist()
    assert trace.fault.tolist() == faults and any(faults)
    # Recording nothing but u, and no samples at all.
    bare = Trace(np.zeros(12), np.zeros((0, N_CTRL)), np.zeros(0, np.bool_))
    assert controller_run(d, new_state(d), np.ascontiguousarray(m), 0.1, bare) == us[-1]
    assert bare.u.tolist() == us
    empty = Trace(np.zeros(0), np.zeros((0, N_CTRL)), np.zeros(0, np.bool_))
    assert controller_run(d, new_state(d), np.zeros((0, N_MEAS)), 0.25, empty) == 0.25


def test_reset_zeroes_the_state_but_u_c_and_keeps_the_offsets() -> None:
    d = toy(initial_u=0.125)
    state = new_state(d)
    assert state.c.tolist() == [0.0, 0.0, 0.125, 0.0, 0.0, 0.0]
    state.c[:] = 1.0
    state.offsets[:] = [0.1, 0.2]
    controller_step(d, state, np.array([np.nan, 0.0, 0.0, 0.05]), 0.0)
    reset_state(state, 0.125)
    assert state.c.tolist() == [0.0, 0.0, 0.125, 0.0, 0.0, 0.0]
    assert state.offsets.tolist() == [0.1, 0.2]
    h = state.health[0]
    assert not h["fault"] and not h["seen"] and h["ok"] == 0 and h["bad"] == 0


def test_the_velocity_reach_counts_every_bad_sample_in_a_row() -> None:
    d = toy(spike=1.0, recover=1)  # reach = spike · h · (bad + 1) = 0.01 · (bad + 1)
    for velocity, spike in [(0.025, False), (0.035, True)]:
        state = new_state(d)
        controller_step(d, state, np.zeros(N_MEAS), 0.0)
        for _ in range(2):
            controller_step(d, state, np.array([0.0, np.nan, 0.0, 0.05]), 0.0)
        assert state.health[0]["bad"] == 2
        controller_step(d, state, np.array([velocity, 0.0, 0.0, 0.05]), 0.0)
        assert bool(state.health[0]["fault"]) == spike, velocity


def test_the_first_sample_sets_the_last_good_readings_even_when_it_is_bad() -> None:
    d = toy(spike=1.0, recover=1)
    state = new_state(d)
    controller_step(d, state, np.array([np.nan, 0.0, 0.0, 0.05]), 0.0)  # bad: no velocity
    assert state.health[0]["fault"] and state.health[0]["good"].tolist() == [0.0, 0.0, 0.0]
    controller_step(d, state, np.array([0.0, 5.0, 0.0, 0.05]), 0.0)  # 5 m/s² from 0: a spike
    assert state.health[0]["fault"]


def test_a_stuck_threshold_of_one_flags_the_first_repeat() -> None:
    d = toy(stuck=1)
    state = new_state(d)
    faults = []
    for _ in range(3):
        controller_step(d, state, np.array([0.0, 0.3, -0.3, 0.05]), 0.0)
        faults.append(bool(state.health[0]["fault"]))
    assert faults == [False, True, True]


def test_a_one_sample_run_records_its_state_and_fault() -> None:
    d = toy()
    state = new_state(d)
    state.c[:] = np.arange(1.0, N_CTRL + 1.0)
    trace = Trace(np.full(1, np.nan), np.full((1, N_CTRL), np.nan), np.ones(1, np.bool_))
    controller_run(d, state, np.array([[np.nan, 0.0, 0.0, 0.05]]), 0.0, trace)
    assert trace.c[0].tolist() == list(np.arange(1.0, N_CTRL + 1.0))
    assert trace.fault.tolist() == [True]
    healthy = Trace(np.full(1, np.nan), np.full((1, N_CTRL), np.nan), np.ones(1, np.bool_))
    controller_run(d, new_state(d), np.zeros((1, N_MEAS)), 0.0, healthy)
    assert healthy.fault.tolist() == [False]


def test_a_new_state_has_one_monitor_record() -> None:
    state = new_state(toy(initial_u=0.25))
    assert state.health.shape == (1,) and state.offsets.shape == (2,)
    assert state.work.shape == (N_CTRL + N_MEAS,) and state.c[CU] == 0.25

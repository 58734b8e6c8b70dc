"""The loop's parameter record, its output row and the rule that keeps rows."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numba
import numpy as np
import pytest

from scanvib.config.params import Config
from scanvib.model import loop
from scanvib.model.plant import FRICTION_CODES


def kernel_record(p: np.void) -> Any:
    """The record as the kernels read it: numba's record, or for plain Python an attribute view."""
    if not numba.config.DISABLE_JIT:
        return p
    return SimpleNamespace(**{name: p[name].item() for name in p.dtype.names})


def odd_config() -> Config:
    """Every packed value different, so that a field read from the wrong place shows."""
    c = Config()
    c = c.with_values("plant", bt_mt=0.71, ct_mt=0.33, ks_ms=1999.0, cs_ms=2.5, d=0.45,
                      friction="viscous_coulomb", friction_static=1.1, friction_coulomb=0.8,
                      friction_viscous=0.25, stick_velocity=3e-4)  # fmt: skip
    c = c.with_values("controller", alpha=55.0, beta=120.0, T=0.07, feedforward=True,
                      passive_input=0.123)  # fmt: skip
    return c.with_values("reference", omega=13.0, xi=0.8, speed=0.04)


def test_the_record_holds_each_setting_under_its_key() -> None:
    config = odd_config()
    p = loop.pack(config)
    expected = {
        **{k: getattr(config.plant, k) for k in ("bt_mt", "ct_mt", "ks_ms", "cs_ms", "d",
                                                  "friction_static", "friction_coulomb",
                                                  "friction_viscous", "stick_velocity")},
        "alpha": 55.0, "beta": 120.0, "T": 0.07, "passive_input": 0.123, "omega": 13.0,
        "xi": 0.8, "speed": 0.04, "friction": FRICTION_CODES["viscous_coulomb"],
        "linear": False, "feedforward": True, "passive": False,
    }  # fmt: skip
    assert set(loop.LOOP_DTYPE.names) == set(expected)
    for name, value in expected.items():
        assert p[name] == value, name
    passive = loop.pack(config.with_values("controller", kind="passive"))
    assert bool(passive["passive"]) and loop.initial_state(passive)[loop.UC] == 0.123


def test_a_table_packs_each_configuration_into_its_row() -> None:
    configs = [odd_config(), Config(), odd_config().with_values("plant", linear=True)]
    table = loop.pack_table(configs)
    assert table.shape == (3,) and table.dtype == loop.LOOP_DTYPE
    for row, config in zip(table, configs, strict=True):
        assert row.tobytes() == loop.pack(config).tobytes()


@pytest.mark.parametrize("last", [0, 1, 5, 6, 7, 30000, 30001])
@pytest.mark.parametrize("every", [1, 2, 3, 7, 10])
def test_kept_rows_are_every_nth_and_the_last(last: int, every: int) -> None:
    expected = sorted(set(range(0, last + 1, every)) | {last})
    assert loop.saved_rows(last, every).tolist() == expected
    assert loop.n_saved(last, every) == len(expected)
    assert [r for r in range(last + 1) if loop.is_saved(r, last, every)] == expected


def test_an_output_row_puts_each_signal_under_its_column() -> None:
    config = odd_config()
    p = kernel_record(loop.pack(config))
    y = np.random.default_rng(5).normal(scale=0.2, size=loop.N_STATES)
    row = np.full(loop.N_OUT, np.nan)
    loop.output_row(1.25, y, p, row)
    u, acc, _f, rel_acc, err_vel, err_acc = loop.signals(y, p)
    by_name = dict(zip(loop.COLUMNS, row, strict=True))
    assert by_name == {
        "t": 1.25, "drive_pos": y[loop.X_T], "drive_vel": y[loop.V_T], "drive_acc": acc,
        "rel_pos": y[loop.XS], "rel_vel": y[loop.VS], "rel_acc": rel_acc, "u": u,
        "ref_vel": y[loop.VTD], "ref_acc": y[loop.ATD], "err_vel": err_vel, "err_acc": err_acc,
    }  # fmt: skip
    # Independently: Eq. (1) with the feed-forward on, u = u_c + (v̇_td + (c_t/m_t) v_td)/(b_t/m_t).
    pl = config.plant
    assert u == pytest.approx(y[loop.UC] + (y[loop.ATD] + pl.ct_mt * y[loop.VTD]) / pl.bt_mt)
    assert acc == pytest.approx(-pl.ct_mt * y[loop.V_T] + pl.bt_mt * u)


def test_saved_rows_are_integer_indices() -> None:
    rows = loop.saved_rows(7, 3)
    assert rows.dtype == np.int64 and rows.tolist() == [0, 3, 6, 7]


def deadzone_written_out(g: float, d: float) -> float:
    return g - d if g > d else (g + d if g < -d else 0.0)


@pytest.mark.parametrize("friction", ["deadzone", "coulomb", "viscous_coulomb", "linear"])
def test_the_head_feels_the_strip_the_disturbance_and_its_friction_law(friction: str) -> None:
    config = odd_config()
    pl = config.plant
    if friction == "linear":
        config = config.with_values("plant", linear=True)
    else:
        config = config.with_values("plant", friction=friction)
    p = kernel_record(loop.pack(config))
    for rel_pos, rel_vel, drive_vel, dist in [(1e-4, 0.01, 0.03, 0.6), (-3e-4, -0.02, 0.01, -0.4),
                                              (2e-4, 0.0, 0.0, 0.05)]:  # fmt: skip
        applied = -pl.cs_ms * rel_vel - pl.ks_ms * rel_pos + dist  # Eq. (3) plus the surface
        head_vel = drive_vel + rel_vel
        if friction == "linear":
            expected = applied
        elif friction == "deadzone":
            expected = deadzone_written_out(applied, pl.d)
        elif abs(head_vel) < pl.stick_velocity:
            expected = deadzone_written_out(applied, pl.friction_static)
        else:
            expected = applied - pl.friction_coulomb * np.sign(head_vel)
            if friction == "viscous_coulomb":
                expected -= pl.friction_viscous * head_vel
        got = loop.head_own_acceleration(rel_pos, rel_vel, drive_vel, dist, p)
        assert got == pytest.approx(expected, rel=1e-12, abs=1e-15), (rel_pos, rel_vel)


@pytest.mark.parametrize("kind", ["paper", "passive"])
@pytest.mark.parametrize("feedforward", [False, True])
def test_rhs_is_the_closed_loop_written_out(kind: str, feedforward: bool) -> None:
    config = odd_config().with_values("controller", kind=kind, feedforward=feedforward)
    config = config.with_values("plant", linear=True)  # Eq. (5): f = g
    pl, ct, ref = config.plant, config.controller, config.reference
    p = kernel_record(loop.pack(config))
    rng = np.random.default_rng(7)
    for _ in range(5):
        _x_t, v_t, xs, vs, q1, q2, u_c, v_td, a_td = y = rng.normal(scale=0.3, size=loop.N_STATES)
        dy = np.full(loop.N_STATES, np.nan)
        loop.rhs(y, p, dy)
        u = u_c + ((a_td + pl.ct_mt * v_td) / pl.bt_mt if feedforward and kind != "passive" else 0)
        acc = -pl.ct_mt * v_t + pl.bt_mt * u  # Eq. (1)
        rel_acc = -pl.cs_ms * vs - pl.ks_ms * xs - acc  # Eqs. (2), (5)
        err_acc = acc - ct.alpha * (q1 - q2) - a_td  # Eq. (12)
        err_vel = v_t - ct.alpha * ct.T * q2 - v_td
        du = -ct.beta * u_c - (ct.beta**2 * err_vel + 2 * ct.beta * err_acc) / pl.bt_mt
        expected = [
            v_t, acc, vs, rel_acc, rel_acc - q1 / ct.T, (q1 - q2) / ct.T,
            0.0 if kind == "passive" else du, a_td,
            ref.omega**2 * (ref.speed - v_td) - 2 * ref.xi * ref.omega * a_td,
        ]  # fmt: skip
        np.testing.assert_allclose(dy, expected, rtol=1e-11, atol=1e-12)
        signals = loop.signals(y, p)
        np.testing.assert_allclose(signals, [u, acc, rel_acc + acc, rel_acc, err_vel, err_acc],
                                   rtol=1e-11, atol=1e-12)  # fmt: skip

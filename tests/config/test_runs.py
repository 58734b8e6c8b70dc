"""Run tables: list columns and lazy Cartesian products give the same runs."""

from __future__ import annotations

import itertools

import pytest
from hypothesis import given
from hypothesis import strategies as st

from scanvib.config.params import PRESETS
from scanvib.config.runs import ProductColumn, RunTable
from scanvib.errors import ParameterError

AXES = {
    "controller.alpha": [0.0, 30.0, 60.0],
    "controller.beta": [5.0, 160.0],
    "simulation.dt": [1e-4, 2e-4, 5e-4, 1e-3],
}


@given(
    st.lists(st.lists(st.integers(), min_size=1, max_size=4), min_size=1, max_size=4),
    st.integers(0, 300),
    st.integers(0, 300),
)
def test_product_columns_are_those_of_itertools_product(
    axes: list[list[int]], start: int, stop: int
) -> None:
    rows = list(itertools.product(*axes))
    for k in range(len(axes)):
        col = ProductColumn(axes, k)
        expected = [row[k] for row in rows]
        assert len(col) == len(rows)
        assert list(col) == expected
        assert col[start:stop] == expected[start:stop]
        assert [col[i] for i in range(-len(rows), 0)] == expected
    with pytest.raises(IndexError):
        ProductColumn(axes, 0)[len(rows)]


def test_product_table_builds_the_configs_of_the_materialised_table() -> None:
    base = PRESETS["paper"]
    grid = RunTable.product(base, AXES)
    rows = list(itertools.product(*AXES.values()))
    listed = RunTable(base, {k: [r[i] for r in rows] for i, k in enumerate(AXES)})
    assert len(grid) == len(listed) == 24 and grid.keys == tuple(AXES)
    assert grid.rows(5, 11) == listed.rows(5, 11)
    assert grid.configs(3, 20) == listed.configs(3, 20)
    by_hand = [
        base.with_values("controller", alpha=a, beta=b).with_values("simulation", dt=dt)
        for a, b, dt in rows
    ]
    assert grid.configs() == by_hand


def test_product_table_validates_only_the_rows_asked_for() -> None:
    base = PRESETS["paper"]
    grid = RunTable.product(base, {"controller.beta": [5.0, -1.0], "controller.T": [0.1]})
    assert grid.configs(0, 1)[0].controller.beta == 5.0
    with pytest.raises(ParameterError, match=r"controller\.beta"):
        grid.configs(1, 2)


def test_sweep_is_a_run_table_of_its_grid() -> None:
    from scanvib.tuning.grid import Axis, Sweep

    base = PRESETS["paper"].with_values("simulation", duration=0.3, dt=1e-3, window_start=0.1)
    axes = [Axis.linspace("controller.beta", 10, 30, 3), Axis.listing("controller.alpha", [0, 60])]
    sweep = Sweep.from_grid(base, axes)
    assert isinstance(sweep.table, RunTable) and len(sweep) == len(sweep.table) == 6
    expected = list(itertools.product([10.0, 20.0, 30.0], [0.0, 60.0]))
    cols = sweep.columns(0, 6)
    assert list(zip(cols["controller.beta"], cols["controller.alpha"], strict=True)) == expected

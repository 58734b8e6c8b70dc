"""Run tables against rows built by hand: slices, steps, lengths and refusals (issue 23).

Mutation testing of the config room left alive: a slice's step dropped, ``stop``
ignored when given, an empty table of length 1, columns of different lengths
accepted. The expected rows here come from plain Python lists and
:meth:`~scanvib.config.params.Config.with_values`, not from another table.
"""

from __future__ import annotations

import itertools

import pytest

from scanvib.config.params import PRESETS
from scanvib.config.runs import ProductColumn, RunTable
from scanvib.errors import ConfigError, ParameterError

PAPER = PRESETS["paper"]
AXES = ((1, 2, 3), ("a", "b"), (0.5, 1.5))


@pytest.mark.parametrize(
    "window",
    [slice(None, None, 2), slice(1, 11, 3), slice(None, None, -1), slice(10, 2, -2),
     slice(-5, None), slice(3, 3), slice(0, 100)],
)  # fmt: skip
def test_product_columns_slice_with_any_step(window: slice) -> None:
    rows = list(itertools.product(*AXES))
    for k in range(len(AXES)):
        assert ProductColumn(AXES, k)[window] == [row[k] for row in rows][window]


def test_an_index_past_the_end_names_the_row() -> None:
    col = ProductColumn(AXES, 0)
    assert col[-1] == 3 and col[-12] == 1
    with pytest.raises(IndexError, match=r"^row 12 of a product of 12 runs$"):
        col[12]
    with pytest.raises(IndexError, match=r"^row -1 of a product of 12 runs$"):
        col[-13]


def test_rows_and_configs_honour_start_and_stop() -> None:
    betas, alphas = [5.0, 10.0, 20.0, 40.0, 80.0], [0.0, 1.0, 2.0, 3.0, 4.0]
    table = RunTable(PAPER, {"controller.beta": betas, "controller.alpha": alphas})
    assert len(table) == 5
    assert table.rows(1, 3) == {"controller.beta": betas[1:3], "controller.alpha": alphas[1:3]}
    assert table.rows(2) == {"controller.beta": betas[2:], "controller.alpha": alphas[2:]}
    assert table.rows() == {"controller.beta": betas, "controller.alpha": alphas}
    pairs = zip(betas, alphas, strict=True)
    by_hand = [PAPER.with_values("controller", beta=b, alpha=a) for b, a in pairs]
    assert table.configs(1, 3) == by_hand[1:3]
    assert table.configs(3) == by_hand[3:]
    assert table.configs() == by_hand


def test_a_table_without_columns_has_no_runs() -> None:
    table = RunTable(PAPER, {})
    assert len(table) == 0 and table.keys == () and table.configs() == []


@pytest.mark.parametrize("lengths", [(2, 3), (1, 2, 3), (4, 1)])
def test_columns_of_different_lengths_are_refused(lengths: tuple[int, ...]) -> None:
    keys = ("controller.beta", "controller.alpha", "controller.T")
    columns = {key: [1.0] * n for key, n in zip(keys, lengths, strict=False)}
    with pytest.raises(ParameterError) as caught:
        RunTable(PAPER, columns)
    assert str(caught.value) == f"run table columns differ in length: {sorted(set(lengths))}"


def test_each_row_passes_every_rule_of_the_dataclasses() -> None:
    # A field's own rule, a section's rule (dt <= duration), a rule across sections.
    with pytest.raises(ParameterError, match=r"^controller\.beta = -1\.0 is out of range"):
        RunTable(PAPER, {"controller.beta": [5.0, -1.0]}).configs()
    table = RunTable(PAPER, {"simulation.dt": [1e-4, 0.6], "simulation.duration": [3.0, 0.5]})
    assert table.configs(0, 1)[0].simulation.dt == 1e-4
    with pytest.raises(ParameterError, match=r"^simulation\.dt = 0\.6 is out of range"):
        table.configs(1, 2)
    with pytest.raises(ParameterError, match=r"^sensors\.enabled = True needs a sampled"):
        RunTable(PAPER, {"sensors.enabled": [True]}).configs()
    with pytest.raises(ConfigError, match=r"^unknown key controller\.gain"):
        RunTable(PAPER, {"controller.gain": [1.0]})


def test_repeated_values_give_equal_but_separate_rows() -> None:
    table = RunTable(PAPER, {"controller.beta": [7.0, 7.0, 9.0, 7.0]})
    got = table.configs()
    assert [c.controller.beta for c in got] == [7.0, 7.0, 9.0, 7.0]
    assert got[0] == got[1] == got[3] == PAPER.with_values("controller", beta=7.0)

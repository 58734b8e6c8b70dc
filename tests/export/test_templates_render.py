"""The C texts of the export read back (issue 23: survivors of the mutation run of room
``export``): every constant the C holds, parsed from the rendered text, is the design's
(float64: to the last bit; float32: the value rounded to single precision)."""

from __future__ import annotations

import math
import re
from dataclasses import replace

import numpy as np
import pytest

from scanvib.config.params import PRESETS
from scanvib.discrete.sampled import N_CTRL, N_MEAS, design_discrete
from scanvib.export.c import PRECISIONS
from scanvib.export.templates import HEADER, SOURCE, TEST_PROGRAM, literal, render_c

INFO = {"version": "9.9.9", "design_id": "0123456789abcdef", "bt_mt": "0.55", "u_floor": "7.5e-4"}
DESIGN = replace(
    design_discrete(PRESETS["mems"]),
    u_max=0.75, rate_max=123.0, spike=8.5, stuck=7, recover=12, initial_u=0.0625,
    clip=np.array([19.5, 18.25]), anti_windup=False,
    Du=np.array([-0.25, 1.5, 2.0, -3.125]), Fu=np.linspace(-1.25, 0.5, N_CTRL) / 3.0,
)  # fmt: skip


def c_number(text: str) -> float:
    """A C literal as a number (INFINITY, casts and the f suffix allowed)."""
    text = text.strip().replace("((double)INFINITY)", "inf").replace("INFINITY", "inf")
    text = text.replace("(", "").replace(")", "")
    return float(text[:-1] if text.endswith("f") and "inf" not in text else text)


def table(source: str, name: str) -> np.ndarray:
    found = re.search(
        rf"static const scanvib_real {name}((?:\[\d+\])+) = \{{(.*?)\}};", source, re.S
    )
    assert found, name
    shape = tuple(int(n) for n in re.findall(r"\d+", found.group(1)))
    values = [c_number(x) for x in re.sub(r"[{}\s]", "", found.group(2)).split(",")]
    return np.array(values).reshape(shape)


def scalar(source: str, name: str) -> str:
    found = re.search(rf"^static const \w+ {name} = ([^;]+);", source, re.M)
    assert found, name
    return found.group(1)


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_every_constant_of_the_c_is_the_designs(precision: str) -> None:
    prec = PRECISIONS[precision]
    texts = render_c(DESIGN, prec, INFO)
    assert set(texts) == {HEADER, SOURCE, TEST_PROGRAM}
    source, header, test = texts[SOURCE], texts[HEADER], texts[TEST_PROGRAM]
    single = precision == "float32"
    as_c = (lambda x: np.float32(x)) if single else (lambda x: np.asarray(x, float))
    state = table(source, "DAD" if single else "AD")
    want = DESIGN.Ad - np.eye(N_CTRL) if single else DESIGN.Ad
    assert state.shape == (N_CTRL, N_CTRL) and np.array_equal(as_c(state), as_c(want))
    assert ("static const scanvib_real AD[" in source) == (not single)
    literals = re.findall(r"static const scanvib_real \w+(?:\[\d+\])+ = \{(.*?)\};", source, re.S)
    entries = [x for t in literals for x in re.sub(r"[{}\s]", "", t).split(",")]
    assert len(entries) == N_CTRL * (N_CTRL + N_MEAS) + 2 * N_CTRL + N_MEAS + 2  # with CLIP
    assert all(x.endswith("f") == single for x in entries if "INFINITY" not in x)
    rows = [
        ("BD", DESIGN.Bd, (N_CTRL, N_MEAS)),
        ("CU_ROW", DESIGN.Cu, (N_CTRL,)),
        ("DU_ROW", DESIGN.Du, (N_MEAS,)),
        ("FU_ROW", DESIGN.Fu, (N_CTRL,)),
    ]
    for name, values, shape in rows:
        got = table(source, name)
        assert got.shape == shape and np.array_equal(as_c(got), as_c(values)), name
    scalars = {"U_MAX": DESIGN.u_max, "RATE_STEP": DESIGN.rate_max * DESIGN.period,
               "SPIKE": DESIGN.spike, "SPIKE_STEP": DESIGN.spike * DESIGN.period,
               "INITIAL_U": DESIGN.initial_u}  # fmt: skip
    for name, value in scalars.items():
        text = scalar(source, name)
        assert text.endswith("f") == single, name
        assert as_c(c_number(text)) == as_c(value), name
    assert np.array_equal(as_c(table(source, "CLIP")), as_c(DESIGN.clip))
    ints = {"STUCK": f"{DESIGN.stuck}u", "RECOVER": f"{DESIGN.recover}u", "ANTI_WINDUP": "0",
            "MONITOR": "1"}  # fmt: skip
    for name, text in ints.items():
        assert scalar(source, name) == text, name
    assert re.search(r"^#define ZERO (\S+)$", source, re.M).group(1) == (
        "0.0f" if single else "0.0"
    )
    assert re.search(r"^#define ONE (\S+)$", source, re.M).group(1) == ("1.0f" if single else "1.0")
    assert f"#define FABS(x) {'fabsf' if single else 'fabs'}(x)" in source
    assert f"#define N_CTRL {N_CTRL}\n" in source and f"#define N_MEAS {N_MEAS}\n" in source
    # the header: type, rate, period, id, form
    assert f"typedef {'float' if single else 'double'} scanvib_real;" in header
    rate = re.search(r"#define SCANVIB_CTRL_SAMPLE_RATE_HZ (\S+)", header).group(1)
    period = re.search(r"#define SCANVIB_CTRL_PERIOD_S (\S+)", header).group(1)
    assert float(rate) == 1.0 / DESIGN.period and float(period) == DESIGN.period
    assert '#define SCANVIB_CTRL_DESIGN_ID "0123456789abcdef"' in header
    assert f"#define SCANVIB_CTRL_DELTA_FORM {int(single)}" in header
    assert f"c[{N_CTRL}];" in header and f"c_low[{N_CTRL}];" in header
    for text in texts.values():
        assert "scanvib 9.9.9" in text and precision in text and "$" not in text
    assert re.search(r"^#define TOL (\S+)$", test, re.M).group(1) == f"{prec.tolerance:.17g}"
    assert re.search(r"^#define U_FLOOR (\S+)$", test, re.M).group(1) == "7.5e-4"


def test_a_design_with_no_limits_writes_infinities() -> None:
    inf2 = np.array([math.inf, math.inf])
    design = replace(DESIGN, u_max=math.inf, rate_max=math.inf, spike=math.inf, clip=inf2,
                     monitor=False, anti_windup=True)  # fmt: skip
    for precision, inf in (("float64", "((double)INFINITY)"), ("float32", "INFINITY")):
        source = render_c(design, PRECISIONS[precision], INFO)[SOURCE]
        for name in ("U_MAX", "RATE_STEP", "SPIKE", "SPIKE_STEP"):
            assert scalar(source, name) == inf
        assert scalar(source, "MONITOR") == "0" and scalar(source, "ANTI_WINDUP") == "1"


@pytest.mark.parametrize("value", [0.1, -2.5e-7, 1e20, 3.0, 123456789.123, 5e-324, -0.0])
def test_a_literal_reads_back_as_its_value(value: float) -> None:
    double = literal(value, False)
    assert float(double) == value and not double.endswith("f")
    assert any(ch in double for ch in ".e")  # a floating constant in C
    single = literal(value, True)
    assert single.endswith("f") and any(ch in single[:-1] for ch in ".e")
    assert np.float32(float(single[:-1])) == np.float32(value)
    mantissa = re.sub(r"e.*", "", single[:-1]).lstrip("-").replace(".", "").lstrip("0")
    assert len(mantissa.rstrip("0") or "0") <= 9  # (float)value, to 9 digits


def test_literals_of_infinity_and_nan() -> None:
    assert literal(-math.inf, False) == "(-((double)INFINITY))"
    assert literal(math.inf, False) == "((double)INFINITY)"
    with pytest.raises(ValueError, match=r"^a design constant is NaN$"):
        literal(math.nan, True)

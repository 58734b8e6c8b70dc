"""C sources of ``scanvib export-c`` (the logic is :mod:`scanvib.export.c`).

The sources are package data, ``*.h.in`` and ``*.c.in`` files beside this
module in ``scanvib/export/templates/``, read with :mod:`importlib.resources`;
:func:`render_c` fills their ``$name`` fields (:class:`string.Template`).

The step of ``scanvib_ctrl.c`` performs the operations of
:func:`scanvib.discrete.controller.controller_step` and
:func:`~scanvib.discrete.controller.is_fault` in the same order, so in double
precision it returns Python's bits. Departures: the health
counters are ``uint32_t`` saturating at 2³² − 1 (Python: float64, the same
below 2³² samples, 49 days at 1 kHz); ``scanvib_ctrl_calibrate`` sums in order
where NumPy's mean sums pairwise (last bits only).

Single precision (:attr:`Precision.delta`) updates the state in delta form: the
increment (A_d − I) c + B_d m, with A_d − I stored (:func:`state_table`), is added
to c with compensation (Kahan summation, the rounding carried in ``c_low``). A_d
itself rounds its slow poles λ ≈ 1 − σh to 24 bits, an error ε/(σh) of the DC gain
that grows with the sample rate; A_d − I keeps them to ε relative, and the
compensation keeps the bits of increments far below the state's last bit.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from importlib import resources
from string import Template

import numpy as np

from scanvib.discrete.sampled import N_CTRL, N_MEAS, DiscreteDesign

__all__ = [
    "COMPENSATED_ADDS",
    "ERROR_DEFINITION",
    "HEADER",
    "MULTIPLY_ADDS",
    "SOURCE",
    "TEMPLATES",
    "TEST_PROGRAM",
    "Precision",
    "literal",
    "render_c",
    "state_table",
    "template",
]

HEADER, SOURCE, TEST_PROGRAM = "scanvib_ctrl.h", "scanvib_ctrl.c", "test_vectors.c"
#: Output file → its template, package data of this module.
TEMPLATES = {
    HEADER: "scanvib_ctrl.h.in",
    SOURCE: "scanvib_ctrl.c.in",
    TEST_PROGRAM: "test_vectors.c.in",
}
#: The error of u that the vector test bounds, per sample (u_ref: Python, float64).
ERROR_DEFINITION = "|u_C - u_ref| / max(|u_ref|, u_floor)"
#: Multiply-adds of one step on its longest path: the output row, then A_d | B_d.
MULTIPLY_ADDS = N_CTRL + N_MEAS + N_CTRL * (N_CTRL + N_MEAS)
#: Adds of the compensated state update of the delta form (4 a state).
COMPENSATED_ADDS = 4 * N_CTRL


@dataclass(frozen=True)
class Precision:
    """One flavour of the export: flag ``name``, C type, accepted error of u, u_floor / u_max,
    and ``delta``: the state update in delta form with compensation (see the module)."""

    name: str
    ctype: str
    tolerance: float
    floor: float
    delta: bool = False


@functools.cache
def template(name: str) -> Template:
    """The template of output file ``name`` (a key of :data:`TEMPLATES`), read once.

    Examples
    --------
    >>> "$design_id" in template("scanvib_ctrl.h").template
    True
    """
    text = resources.files(__name__).joinpath(TEMPLATES[name]).read_text(encoding="utf-8")
    return Template(text)


def literal(value: float, single: bool) -> str:
    """C literal: ``%.17g`` (double) or the float32 value (``%.9g``, = ``(float)value``) + f.

    Examples
    --------
    ``INFINITY`` is a float constant in C99; the double build casts it, so that
    clang's ``-Wdouble-promotion`` does not see an implicit promotion.

    >>> literal(0.1, False), literal(0.1, True), literal(2.0, False), literal(float("inf"), True)
    ('0.10000000000000001', '0.100000001f', '2.0', 'INFINITY')
    >>> literal(float("inf"), False), literal(-float("inf"), True)
    ('((double)INFINITY)', '(-INFINITY)')
    """
    value = float(value)
    if math.isinf(value):
        text = "INFINITY" if single else "((double)INFINITY)"
        return text if value > 0 else f"(-{text})"
    if math.isnan(value):
        raise ValueError("a design constant is NaN")
    text = f"{float(np.float32(value)):.9g}" if single else f"{value:.17g}"
    return text + ("" if any(ch in text for ch in ".e") else ".0") + ("f" if single else "")


def _table(name: str, values: np.ndarray, single: bool, comment: str) -> str:
    values = np.asarray(values, dtype=float)
    rows = ["{" + ", ".join(literal(v, single) for v in r) + "}" for r in np.atleast_2d(values)]
    body = rows[0][1:-1] if values.ndim == 1 else ",\n    ".join(rows)
    shape = "".join(f"[{n}]" for n in values.shape)
    return f"/* {comment} */\nstatic const scanvib_real {name}{shape} = {{\n    {body}}};\n"


def state_table(design: DiscreteDesign, prec: Precision) -> np.ndarray:
    """The state matrix the C stores (float64): A_d, or A_d − I in the delta form.

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> from scanvib.discrete.sampled import design_discrete
    >>> d = design_discrete(PRESETS["mems"])
    >>> bool(np.all(state_table(d, Precision("f", "float", 1e-3, 1.0, True)) == d.Ad - np.eye(6)))
    True
    """
    return design.Ad - np.eye(N_CTRL) if prec.delta else design.Ad


def render_c(design: DiscreteDesign, prec: Precision, info: dict[str, str]) -> dict[str, str]:
    """The three C files; ``info``: version, design_id, bt_mt, u_floor (text)."""
    single = prec.ctype == "float"
    state = (
        _table("DAD", state_table(design, prec), single,
               "A_d - I: c[k+1] = c[k] + (DAD c[k] + BD m[k]), added with compensation")
        if prec.delta
        else _table("AD", design.Ad, single, "A_d = e^(A_c h): c[k+1] = AD c[k] + BD m[k]")
    )  # fmt: skip
    tables = "\n".join([
        state,
        _table("BD", design.Bd, single, "B_d over [drive_vel, drive_acc, head_acc, command]"),
        _table("CU_ROW", design.Cu, single, "the control law: u = CU_ROW . c + DU_ROW . m"),
        _table("DU_ROW", design.Du, single, "feedthrough of the offset-corrected inputs"),
        _table("FU_ROW", design.Fu, single, "fallback during a fault: u = FU_ROW . c"),
    ])  # fmt: skip
    common = {"precision": prec.name, "n_ctrl": N_CTRL, "version": info["version"],
              "design_id": info["design_id"], "delta_form": int(prec.delta)}  # fmt: skip
    header = template(HEADER).substitute(
        common, ctype=prec.ctype, bt_mt=info["bt_mt"],
        rate=literal(1.0 / design.period, False), period=literal(design.period, False),
    )  # fmt: skip
    source = template(SOURCE).substitute(
        common, n_meas=N_MEAS, tables=tables, zero=literal(0.0, single),
        one=literal(1.0, single), fabs="fabsf" if single else "fabs",
        u_max=literal(design.u_max, single),
        rate_step=literal(design.rate_max * design.period, single),
        anti_windup=int(design.anti_windup), spike=literal(design.spike, single),
        spike_step=literal(design.spike * design.period, single), stuck=int(design.stuck),
        clip=", ".join(literal(float(x), single) for x in design.clip),
        recover=int(design.recover), initial_u=literal(design.initial_u, single),
        monitor=int(design.monitor),
    )  # fmt: skip
    test = template(TEST_PROGRAM).substitute(
        common, error=ERROR_DEFINITION, tolerance=f"{prec.tolerance:.17g}",
        u_floor=info["u_floor"],
    )  # fmt: skip
    return {HEADER: header, SOURCE: source, TEST_PROGRAM: test}

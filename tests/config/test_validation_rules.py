"""Every rule of :func:`scanvib.config.validation.coerce_value`, at its boundaries (issue 23).

Mutation testing of the config room left these alive: a bound compared with
``>=`` for ``>``, an upper bound dropped, a lower-cased ``"TRUE"`` refused, the
allowed range missing from a message. Each case here gives a field's metadata
(declared as the parameter dataclasses declare it), one value, and what must come
back: the normalised value, or the one-line refusal naming the field, the value
and what is allowed.
"""

from __future__ import annotations

import math
from typing import Any

import pytest

from scanvib.config.validation import MATCHED, choice, coerce_value, flag, integer, num
from scanvib.errors import ParameterError


def meta(declared: Any) -> dict[str, Any]:
    """The metadata of a field declared with num, flag, integer or choice."""
    return dict(declared.metadata)


POSITIVE = meta(num(1.0, "s", gt=0.0, le=5.0))  # 0 < x <= 5
NONNEG = meta(num(1.0, "m", ge=0.0))  # x >= 0
FREE = meta(num(1.0, "1"))  # any finite number
UNLIMITED = meta(num(1.0, "N", gt=0.0, inf=True))  # 0 < x, +inf allowed
COUNT = meta(integer(3, "1", ge=1, le=10))  # 1 <= n <= 10
OPEN_COUNT = meta(integer(3, "1", ge=0))  # n >= 0
SWITCH = meta(flag(False))
KIND = meta(choice("a", ("a", "b")))
OPTIONAL = {**NONNEG, "kind": "optional_float"}
TEXT = {"kind": "text"}


@pytest.mark.parametrize(
    ("field_meta", "value", "expected"),
    [
        (SWITCH, True, True),
        (SWITCH, False, False),
        (SWITCH, "TRUE", True),
        (SWITCH, "False", False),
        (SWITCH, "true", True),
        (KIND, "b", "b"),
        (TEXT, "any text", "any text"),
        (OPTIONAL, None, None),
        (OPTIONAL, MATCHED, None),
        (OPTIONAL, 0.5, 0.5),
        (OPTIONAL, "0.25", 0.25),
        (COUNT, 1, 1),  # both bounds are inclusive
        (COUNT, 10, 10),
        (COUNT, "7", 7),
        (COUNT, " 7 ", 7),
        (COUNT, 4.0, 4),
        (COUNT, 1.0, 1),  # the same bounds for a whole float
        (COUNT, 10.0, 10),
        (COUNT, "4.0", 4),
        (OPEN_COUNT, 0, 0),
        (OPEN_COUNT, 10**6, 10**6),
        (POSITIVE, 5.0, 5.0),  # le is inclusive
        (POSITIVE, 5, 5.0),
        (POSITIVE, 1e-300, 1e-300),  # gt is strict, but anything above passes
        (POSITIVE, "2.5", 2.5),
        (NONNEG, 0.0, 0.0),  # ge is inclusive
        (NONNEG, 1e300, 1e300),
        (FREE, -1e300, -1e300),
        (UNLIMITED, math.inf, math.inf),
        (UNLIMITED, "inf", math.inf),
    ],
)
def test_accepted_values_come_back_normalised(
    field_meta: dict[str, Any], value: Any, expected: Any
) -> None:
    got = coerce_value("sec", "key", field_meta, value)
    assert got == expected and type(got) is type(expected)


@pytest.mark.parametrize(
    ("field_meta", "value", "allowed", "problem"),
    [
        (SWITCH, "yes", "true or false", "is invalid"),
        (SWITCH, 1, "true or false", "is invalid"),
        (SWITCH, None, "true or false", "is invalid"),
        (KIND, "c", "a, b", "is invalid"),
        (TEXT, 3, "a string", "is invalid"),
        (OPTIONAL, "much", "a finite number >= 0 or 'matched'", "is not a number"),
        (OPTIONAL, -0.5, "a finite number >= 0", "is out of range"),
        (COUNT, 0, "an integer >= 1 and <= 10", "is out of range"),
        (COUNT, 11, "an integer >= 1 and <= 10", "is out of range"),
        (COUNT, "11", "an integer >= 1 and <= 10", "is out of range"),
        (COUNT, 2.5, "an integer >= 1 and <= 10", "is out of range"),
        (COUNT, 0.0, "an integer >= 1 and <= 10", "is out of range"),
        (COUNT, 11.0, "an integer >= 1 and <= 10", "is out of range"),
        (COUNT, math.inf, "an integer >= 1 and <= 10", "is out of range"),
        (COUNT, math.nan, "an integer >= 1 and <= 10", "is out of range"),
        (COUNT, "many", "a finite number >= 1 and <= 10", "is not a number"),
        (OPEN_COUNT, -1, "an integer >= 0", "is out of range"),
        (OPEN_COUNT, -1.0, "an integer >= 0", "is out of range"),
        (OPEN_COUNT, True, "a finite number >= 0", "is not a number"),
        (POSITIVE, 0.0, "a finite number > 0 and <= 5", "is out of range"),
        (POSITIVE, -1.0, "a finite number > 0 and <= 5", "is out of range"),
        (POSITIVE, 5.000001, "a finite number > 0 and <= 5", "is out of range"),
        (POSITIVE, math.inf, "a finite number > 0 and <= 5", "is out of range"),
        (POSITIVE, math.nan, "a finite number > 0 and <= 5", "is out of range"),
        (POSITIVE, "fast", "a finite number > 0 and <= 5", "is not a number"),
        (POSITIVE, False, "a finite number > 0 and <= 5", "is not a number"),
        (NONNEG, -1e-300, "a finite number >= 0", "is out of range"),
        (FREE, math.inf, "a finite number", "is out of range"),
        (FREE, -math.inf, "a finite number", "is out of range"),
        (FREE, [1.0], "a finite number", "is not a number"),
        (UNLIMITED, -math.inf, "a number (inf allowed) > 0", "is out of range"),
        (UNLIMITED, math.nan, "a number (inf allowed) > 0", "is out of range"),
        (UNLIMITED, 0.0, "a number (inf allowed) > 0", "is out of range"),
    ],
)
def test_refusals_name_the_field_the_value_and_what_is_allowed(
    field_meta: dict[str, Any], value: Any, allowed: str, problem: str
) -> None:
    with pytest.raises(ParameterError) as caught:
        coerce_value("sec", "key", field_meta, value)
    # An integer field reads decimal text as the integer it spells, and says so.
    shown = int(value) if isinstance(value, str) and value.strip().isdigit() else value
    assert str(caught.value) == f"sec.key = {shown!r} {problem}; allowed: {allowed}"


def test_an_exact_integer_is_not_rounded_through_a_float() -> None:
    big = 2**53 + 1  # a float would make it 2**53
    assert coerce_value("sec", "key", OPEN_COUNT, big) == big
    assert coerce_value("sec", "key", OPEN_COUNT, str(big)) == big


def test_declarations_carry_kind_unit_bounds_doc_and_default() -> None:
    declared = num(2.0, "s", gt=0.0, le=5.0, doc="a time")
    assert declared.default == 2.0
    assert meta(declared) == {"kind": "float", "unit": "s", "gt": 0.0, "ge": None, "le": 5.0,
                              "inf": False, "doc": "a time"}  # fmt: skip
    assert meta(num(1.0, "m")) == {"kind": "float", "unit": "m", "gt": None, "ge": None,
                                   "le": None, "inf": False, "doc": ""}  # fmt: skip
    assert meta(num(1.0, "N", inf=True))["inf"] is True
    declared = flag(True, doc="on")
    assert declared.default is True and meta(declared) == {"kind": "bool", "doc": "on"}
    assert meta(flag(False)) == {"kind": "bool", "doc": ""}
    declared = integer(3, "1", ge=1, le=9, doc="n")
    assert declared.default == 3
    assert meta(declared) == {"kind": "int", "unit": "1", "ge": 1, "le": 9, "doc": "n"}
    assert meta(integer(0, "1", ge=0)) == {"kind": "int", "unit": "1", "ge": 0, "le": None,
                                          "doc": ""}  # fmt: skip
    declared = choice("a", ("a", "b"), doc="which")
    assert declared.default == "a"
    assert meta(declared) == {"kind": "choice", "choices": ("a", "b"), "doc": "which"}
    assert meta(choice("a", ("a",))) == {"kind": "choice", "choices": ("a",), "doc": ""}

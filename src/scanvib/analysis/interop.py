"""Bridge to python-control (the optional extra ``scanvib[control]``).

``control`` is imported only when :func:`to_statespace` is called, so the rest
of scanvib works without it.
"""

from __future__ import annotations

import importlib
from typing import Any

from scanvib.config.params import Config
from scanvib.errors import ScanvibError
from scanvib.model.linear import loop_gain_model, model


def _control() -> Any:
    try:
        return importlib.import_module("control")
    except ImportError:
        raise ScanvibError(
            "python-control is not installed; install the extra: pip install 'scanvib[control]'"
        ) from None


def to_statespace(config: Config, which: str = "closed") -> Any:
    """The linearised model as a ``control.StateSpace`` with named signals.

    Parameters
    ----------
    config : Config
        The design.
    which : {'closed', 'plant', 'controller', 'loop'}
        Closed loop (inputs v_td, v̇_td, δ), plant (inputs u, δ), controller
        (inputs ẋ_t, ẍ_t, x̃̈_s, v_td, v̇_td; output u, …) or the loop gain
        broken at u. See :mod:`scanvib.model.linear` for the states and outputs.

    Raises
    ------
    ScanvibError
        If python-control is missing or ``which`` is unknown.
    """
    ct = _control()
    m = loop_gain_model(config) if which == "loop" else model(config, which)
    return ct.ss(
        m.A,
        m.B,
        m.C,
        m.D,
        states=list(m.states),
        inputs=list(m.inputs),
        outputs=list(m.outputs),
        name=f"scanvib_{which}",
    )

"""The linearised models as python-control ``StateSpace`` objects, with named signals.

python-control is a dependency of scanvib; this module is where it meets
:mod:`scanvib.model.linear` (the margins of
:func:`scanvib.analysis.margins.stability_margins` go through
:func:`as_statespace`). It is imported only when a model is asked for as a
python-control object: ``import control`` takes seconds and loads
``matplotlib.pyplot`` (see :mod:`scanvib.model.linear`).

Examples
--------
>>> import control
>>> from scanvib.analysis.interop import to_statespace
>>> from scanvib.config.params import Config
>>> loop = to_statespace(Config(), "closed")
>>> isinstance(loop, control.StateSpace), loop.input_labels
(True, ['ref_vel', 'ref_acc', 'disturbance'])
"""

from __future__ import annotations

from typing import Any

from scanvib.config.params import Config
from scanvib.errors import ParameterError
from scanvib.model.linear import StateSpaceModel, loop_gain_model, model

__all__ = ["WHICH", "as_statespace", "to_statespace"]

#: The models :func:`to_statespace` can build.
WHICH = ("closed", "plant", "controller", "loop")


def as_statespace(m: StateSpaceModel, name: str | None = None) -> Any:
    """``m`` as a ``control.StateSpace`` with its states, inputs and outputs named.

    Parameters
    ----------
    m : StateSpaceModel
        A realization of :mod:`scanvib.model.linear`.
    name : str, optional
        The system's name (python-control numbers unnamed systems).

    Returns
    -------
    control.StateSpace
        The same A, B, C, D (continuous time).

    Examples
    --------
    >>> from scanvib.analysis.interop import as_statespace
    >>> from scanvib.config.params import Config
    >>> from scanvib.model.linear import plant_model
    >>> sys = as_statespace(plant_model(Config()), "plant")
    >>> sys.state_labels, sys.input_labels
    (['drive_vel', 'rel_pos', 'rel_vel'], ['u', 'disturbance'])
    """
    import control

    return control.ss(
        m.A,
        m.B,
        m.C,
        m.D,
        states=list(m.states),
        inputs=list(m.inputs),
        outputs=list(m.outputs),
        name=name,
    )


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
    ParameterError
        If ``which`` is unknown, or ``'loop'`` is asked of a passive design.

    Examples
    --------
    The loop gain's margins by python-control itself (phase margin in degrees,
    at the gain crossover in rad/s):

    >>> import control
    >>> from scanvib.analysis.interop import to_statespace
    >>> from scanvib.config.params import Config
    >>> gm, pm, sm, wpc, wgc, wms = control.stability_margins(to_statespace(Config(), "loop"))
    >>> round(float(pm), 2), round(float(wgc), 1)
    (91.84, 302.8)
    """
    if which not in WHICH:
        raise ParameterError(f"which = {which!r} is invalid; allowed: {', '.join(WHICH)}")
    m = loop_gain_model(config) if which == "loop" else model(config, which)
    return as_statespace(m, name=f"scanvib_{which}")

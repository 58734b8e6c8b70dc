"""The slots of a sampled controller's state c and measurement vector m.

Every :class:`~scanvib.discrete.sampled.DiscreteDesign` (the paper's
controller, the baselines, the rig controller) keeps this layout, so that
the compiled step (:func:`scanvib.discrete.controller.controller_step`), its
fault fallback and back-calculation anti-windup, and the C export treat them
all alike:

    c = [q₁, q₂, u_c, v_td, v̇_td, b̂]        m = [ẋ_t, ẍ_t, ẍ_s, V_cmd]

q₁, q₂: the estimator of Eq. (11) (held during a sensor fault); u_c: the
state the anti-windup moves; v_td, v̇_td: the reference filter of Eq. (10),
which keeps running during a fault; b̂: the offset tracker. m holds the
encoder velocity, the drive and head accelerometers and the speed command.

Examples
--------
>>> N_CTRL, N_MEAS, CU, M_CMD
(6, 4, 2, 3)
"""

from __future__ import annotations

__all__ = [
    "CATD",
    "CBIAS",
    "CQ1",
    "CQ2",
    "CU",
    "CVTD",
    "M_ACC",
    "M_CMD",
    "M_HEAD",
    "M_VEL",
    "N_CTRL",
    "N_MEAS",
]

#: Size of the controller state c.
N_CTRL = 6
CQ1, CQ2, CU, CVTD, CATD, CBIAS = range(N_CTRL)
#: Size of the measurement vector m.
N_MEAS = 4
M_VEL, M_ACC, M_HEAD, M_CMD = range(N_MEAS)

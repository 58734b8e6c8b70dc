"""The linearised loop in state-space form: plant, controller and closed loop.

All matrices are derived from the same :class:`~scanvib.config.params.Config` the
simulator uses, with the plant linearised as in Eqs. (4)-(5) (f = g, no dead
zone). The drive position x_t is dropped: it is a pure integrator of ẋ_t that
nothing feeds back, so it would only add a pole at s = 0.

Plant (Eqs. 1, 2, 5), states [ẋ_t, x̃_s, x̃̇_s], inputs [u, δ]::

    ẍ_t  = −(c_t/m_t) ẋ_t + (b_t/m_t) u                              (1)
    x̃̈_s = −(c_s/m_s) x̃̇_s − (k_s/m_s) x̃_s + δ − ẍ_t               (2), (5)

δ is a disturbance acceleration acting on the detection unit (added to f in
Eq. 2), in m/s². Measured outputs: ẋ_t, ẍ_t and x̃̈_s (Table 1, A1-A3).

Controller (Eqs. 11, 12, 17), states [q₁, q₂, u_c], inputs [ẋ_t, ẍ_t, x̃̈_s,
v_td, v̇_td]::

    q̇₁ = x̃̈_s − q₁/T,   q̇₂ = (q₁ − q₂)/T                             (11)
    x̃̇_t = ẋ_t − αT q₂ − v_td,   x̃̈_t = ẍ_t − α(q₁ − q₂) − v̇_td       (9), (12)
    u̇_c = −β u_c − (m_t/b_t)(β² x̃̇_t + 2β x̃̈_t)                      (17)
    u   = u_c [+ (m_t/b_t)(v̇_td + (c_t/m_t) v_td) with feed-forward]

The controller has no feedthrough from the measurements to u, so closing the
loop is well posed. For ``controller.kind = 'passive'`` the input is held
constant: in the linearised (deviation) model the loop is the plant alone, and
its poles are the roots of s² + (c_s/m_s)s + k_s/m_s and −c_t/m_t.

Units: velocities m/s, accelerations m/s², positions m, u in input units.

python-control
--------------
:func:`scanvib.analysis.interop.to_statespace` turns any of these models into a
``control.StateSpace`` with the same named states, inputs and outputs, and the
margins of :func:`scanvib.analysis.margins.stability_margins` are found with
``control.stability_margins``. The matrices, the poles and the frequency
responses stay plain NumPy here, for three measured reasons (2-core machine,
python-control 0.10.2 without Slycot):

* importing ``control`` takes 3.5-4 s here, as it loads SciPy's signal
  package and ``matplotlib.pyplot`` (0.1 s once those are loaded); this room
  is imported by every sampled run's preflight (the sample-rate rule needs
  the poles), where the core must stay free of figures;
* ``StateSpace.poles()`` is ``numpy.linalg.eigvals(A)``, the same call as
  :meth:`StateSpaceModel.poles` (the values are bit-identical), but building
  the ``StateSpace`` costs 0.13 ms against 0.32 ms for the whole closed loop,
  and a stability map builds one loop per grid point (5 649 in ``scanvib
  analyze``);
* ``StateSpace.frequency_response`` solves one linear system per frequency
  in a Python loop: 0.24-0.30 s for the 4001 frequencies of the margin
  search, against 0.023 s for :func:`transfer`, which solves them in one
  batched call (the values agree to the last bit on the paper's loop).

Examples
--------
>>> from scanvib.config.params import Config
>>> from scanvib.model.linear import closed_loop_model
>>> loop = closed_loop_model(Config())
>>> loop.states
('drive_vel', 'rel_pos', 'rel_vel', 'estimator_q1', 'estimator_q2', 'controller_u')
>>> bool(loop.poles().real.max() < 0)  # the paper's design is stable
True
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scanvib.config.params import Config
from scanvib.errors import ParameterError

__all__ = [
    "CLOSED_INPUTS",
    "CLOSED_OUTPUTS",
    "CONTROLLER_INPUTS",
    "CONTROLLER_OUTPUTS",
    "CONTROLLER_STATES",
    "MEASURED",
    "PLANT_INPUTS",
    "PLANT_OUTPUTS",
    "PLANT_STATES",
    "StateSpaceModel",
    "closed_loop_model",
    "controller_model",
    "loop_gain_model",
    "model",
    "plant_model",
    "transfer",
]

#: Closed-loop inputs: the reference signals and the disturbance on the detection unit.
CLOSED_INPUTS = ("ref_vel", "ref_acc", "disturbance")
#: Closed-loop outputs (names as in :data:`scanvib.model.loop.COLUMNS` where they exist).
CLOSED_OUTPUTS = (
    "drive_vel",
    "drive_acc",
    "rel_pos",
    "rel_vel",
    "rel_acc",
    "u",
    "velocity_estimate",
    "err_vel",
    "err_acc",
)
PLANT_STATES = ("drive_vel", "rel_pos", "rel_vel")
PLANT_INPUTS = ("u", "disturbance")
PLANT_OUTPUTS = ("drive_vel", "drive_acc", "rel_pos", "rel_vel", "rel_acc")
MEASURED = ("drive_vel", "drive_acc", "rel_acc")
CONTROLLER_STATES = ("estimator_q1", "estimator_q2", "controller_u")
CONTROLLER_INPUTS = (*MEASURED, "ref_vel", "ref_acc")
CONTROLLER_OUTPUTS = ("u", "velocity_estimate", "err_vel", "err_acc")


@dataclass(frozen=True)
class StateSpaceModel:
    """A linear model ẋ = A x + B v, y = C x + D v with named signals.

    Attributes
    ----------
    A, B, C, D : numpy.ndarray
        The realization, shapes (n, n), (n, m), (p, n), (p, m).
    states, inputs, outputs : tuple of str
        Names of the n states, m inputs and p outputs.

    Examples
    --------
    A first-order lag ẋ = −2x + v, y = 3x, with H(s) = 3/(s + 2):

    >>> import numpy as np
    >>> from scanvib.model.linear import StateSpaceModel
    >>> lag = StateSpaceModel(np.array([[-2.0]]), np.array([[1.0]]), np.array([[3.0]]),
    ...                       np.zeros((1, 1)), ("x",), ("v",), ("y",))
    >>> lag.poles()
    array([-2.+0.j])
    >>> lag.frequency_response(np.array([0.0, 2.0]), "y", "v")
    array([1.5 +0.j  , 0.75-0.75j])
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]

    def poles(self) -> np.ndarray:
        """Eigenvalues of A, in rad/s, sorted by real part then imaginary part."""
        if self.A.shape[0] == 0:
            return np.zeros(0, dtype=complex)
        ev = np.linalg.eigvals(self.A).astype(complex)
        return ev[np.lexsort((ev.imag, ev.real))]

    def input_index(self, name: str) -> int:
        """Position of an input by name (ParameterError if unknown)."""
        return _index(self.inputs, name, "input")

    def output_index(self, name: str) -> int:
        """Position of an output by name (ParameterError if unknown)."""
        return _index(self.outputs, name, "output")

    def frequency_response(self, omega: np.ndarray, output: str, input: str) -> np.ndarray:
        """Complex response H(jω) from one input to one output.

        Parameters
        ----------
        omega : array_like
            Angular frequencies, in rad/s.
        output, input : str
            Signal names.

        Returns
        -------
        numpy.ndarray
            H(jω) = C (jωI − A)⁻¹ B + D for that channel, one value per ω.
        """
        i, j = self.output_index(output), self.input_index(input)
        return transfer(self.A, self.B[:, [j]], self.C[[i], :], self.D[i, j], omega)


def _index(names: tuple[str, ...], name: str, what: str) -> int:
    try:
        return names.index(name)
    except ValueError:
        raise ParameterError(f"unknown {what} {name!r}; allowed: {', '.join(names)}") from None


def transfer(
    A: np.ndarray, b: np.ndarray, c: np.ndarray, d: float, omega: np.ndarray
) -> np.ndarray:
    """c (jωI − A)⁻¹ b + d for a single-input single-output channel, per ω (rad/s).

    All frequencies are solved in one batched :func:`numpy.linalg.solve` (see the
    module docstring for why this is not python-control's frequency response).

    Parameters
    ----------
    A : numpy.ndarray
        State matrix, (n, n), in 1/s.
    b : numpy.ndarray
        Input column, (n, 1).
    c : numpy.ndarray
        Output row, (1, n).
    d : float
        Feedthrough.
    omega : array_like
        Angular frequencies, in rad/s.

    Returns
    -------
    numpy.ndarray
        The complex response, one value per ω.

    Examples
    --------
    >>> import numpy as np
    >>> from scanvib.model.linear import transfer
    >>> transfer(np.array([[-2.0]]), np.array([[1.0]]), np.array([[3.0]]), 0.0, [0.0, 2.0])
    array([1.5 +0.j  , 0.75-0.75j])
    """
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    n = A.shape[0]
    out = np.full(omega.shape, complex(d))
    if n == 0:
        return out
    M = 1j * omega[:, None, None] * np.eye(n) - A  # (jωI − A), one per ω
    x = np.linalg.solve(M, np.broadcast_to(b.astype(complex), (omega.size, n, 1)))
    return out + (c @ x)[:, 0, 0]


def plant_model(config: Config) -> StateSpaceModel:
    """The linearised plant of Eqs. (1), (2) and (5).

    States [ẋ_t, x̃_s, x̃̇_s]; inputs [u, δ] (δ: disturbance acceleration on the
    detection unit, m/s²); outputs [ẋ_t, ẍ_t, x̃_s, x̃̇_s, x̃̈_s].

    Examples
    --------
    The poles are −c_t/m_t and the roots of s² + (c_s/m_s)s + k_s/m_s:

    >>> from scanvib.config.params import Config
    >>> from scanvib.model.linear import plant_model
    >>> plant_model(Config()).poles().round(4)
    array([-0.94-50.1709j, -0.94+50.1709j, -0.55 +0.j    ])
    """
    p = config.plant
    bt, ct, ks, cs = p.bt_mt, p.ct_mt, p.ks_ms, p.cs_ms
    # Rows of the drive acceleration (Eq. 1) and the relative acceleration (Eqs. 2, 5)
    # as functions of [state | input].
    drive_acc = np.array([-ct, 0.0, 0.0, bt, 0.0])  # Eq. (1)
    rel_acc = np.array([0.0, -ks, -cs, 0.0, 1.0]) - drive_acc  # Eq. (2) with f = g + δ
    A = np.array([drive_acc[:3], [0.0, 0.0, 1.0], rel_acc[:3]])
    B = np.array([drive_acc[3:], [0.0, 0.0], rel_acc[3:]])
    rows = np.array(
        [
            [1.0, 0.0, 0.0, 0.0, 0.0],  # ẋ_t
            drive_acc,  # ẍ_t
            [0.0, 1.0, 0.0, 0.0, 0.0],  # x̃_s
            [0.0, 0.0, 1.0, 0.0, 0.0],  # x̃̇_s
            rel_acc,  # x̃̈_s
        ]
    )
    return StateSpaceModel(
        A, B, rows[:, :3], rows[:, 3:], PLANT_STATES, PLANT_INPUTS, PLANT_OUTPUTS
    )


def controller_model(config: Config) -> StateSpaceModel:
    """The controller of Eqs. (11), (12) and (17) as a linear system.

    States [q₁, q₂, u_c]; inputs [ẋ_t, ẍ_t, x̃̈_s, v_td, v̇_td]; outputs [u, w,
    x̃̇_t, x̃̈_t]. With ``feedforward`` the output u also carries
    (m_t/b_t)(v̇_td + (c_t/m_t) v_td). For a passive configuration the
    controller has no states and u (a deviation from the held input) is 0.

    Examples
    --------
    The poles are −β (Eq. 17) and −1/T twice (Eq. 11):

    >>> from scanvib.config.params import Config
    >>> from scanvib.model.linear import controller_model
    >>> controller_model(Config()).poles().round(6)  # β = 160 1/s, T = 0.1 s
    array([-160.+0.j,  -10.+0.j,  -10.+0.j])
    """
    c, p = config.controller, config.plant
    bt, ct = p.bt_mt, p.ct_mt
    if c.kind == "passive":
        return StateSpaceModel(
            np.zeros((0, 0)),
            np.zeros((0, len(CONTROLLER_INPUTS))),
            np.zeros((len(CONTROLLER_OUTPUTS), 0)),
            np.zeros((len(CONTROLLER_OUTPUTS), len(CONTROLLER_INPUTS))),
            (),
            CONTROLLER_INPUTS,
            CONTROLLER_OUTPUTS,
        )
    alpha, beta, T = c.alpha, c.beta, c.T
    # Error signals (Eqs. 9, 12) as rows over [q1, q2, u_c | ẋ_t, ẍ_t, x̃̈_s, v_td, v̇_td].
    err_vel = np.array([0.0, -alpha * T, 0.0, 1.0, 0.0, 0.0, -1.0, 0.0])  # x̃̇_t
    err_acc = np.array([-alpha, alpha, 0.0, 0.0, 1.0, 0.0, 0.0, -1.0])  # x̃̈_t
    q1_dot = np.array([-1.0 / T, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0])  # Eq. (11)
    q2_dot = np.array([1.0 / T, -1.0 / T, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # Eq. (11)
    uc = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    u_dot = -beta * uc - (beta**2 * err_vel + 2.0 * beta * err_acc) / bt  # Eq. (17)
    u_out = uc.copy()
    if c.feedforward:  # u_ff = (m_t/b_t)(v̇_td + (c_t/m_t) v_td), beyond the paper
        u_out[6] += ct / bt
        u_out[7] += 1.0 / bt
    w = np.array([1.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # w = q₁ − q₂ (Eq. 11)
    dyn = np.array([q1_dot, q2_dot, u_dot])
    out = np.array([u_out, w, err_vel, err_acc])
    return StateSpaceModel(
        dyn[:, :3],
        dyn[:, 3:],
        out[:, :3],
        out[:, 3:],
        CONTROLLER_STATES,
        CONTROLLER_INPUTS,
        CONTROLLER_OUTPUTS,
    )


def closed_loop_model(config: Config) -> StateSpaceModel:
    """The closed loop: plant and controller connected through u.

    States [ẋ_t, x̃_s, x̃̇_s, q₁, q₂, u_c] (passive: [ẋ_t, x̃_s, x̃̇_s]);
    inputs [v_td, v̇_td, δ]; outputs :data:`CLOSED_OUTPUTS`.

    The measured plant outputs y_m = [ẋ_t, ẍ_t, x̃̈_s] feed the controller; the
    controller's u feeds the plant. With x_p, x_k the plant and controller
    states and r = [v_td, v̇_td]::

        u   = C_ku x_k + D_ku,r r                      (no feedthrough from y_m)
        y_m = C_m x_p + D_m,u u + D_m,δ δ
        ẋ_p = A_p x_p + B_p,u u + B_p,δ δ
        ẋ_k = A_k x_k + B_k,m y_m + B_k,r r

    Examples
    --------
    >>> from scanvib.config.params import Config
    >>> from scanvib.model.linear import closed_loop_model
    >>> loop = closed_loop_model(Config())
    >>> loop.inputs
    ('ref_vel', 'ref_acc', 'disturbance')
    >>> round(float(loop.poles().real.max()), 4)  # the dominant pole, 1/s
    -7.0611
    """
    plant, ctrl = plant_model(config), controller_model(config)
    n_p, n_k = plant.A.shape[0], ctrl.A.shape[0]
    m_idx = [plant.output_index(n) for n in MEASURED]
    km_idx = [ctrl.input_index(n) for n in MEASURED]
    kr_idx = [ctrl.input_index(n) for n in ("ref_vel", "ref_acc")]
    iu, idist = plant.input_index("u"), plant.input_index("disturbance")
    ku = ctrl.output_index("u")
    if np.any(ctrl.D[ku, km_idx] != 0.0):  # pragma: no cover - structural guarantee
        raise ParameterError("controller has feedthrough from measurements to u")

    # u as a row over [x_p | x_k | r | δ].
    n = n_p + n_k
    u_row = np.zeros(n + 3)
    u_row[n_p:n] = ctrl.C[ku]
    u_row[n : n + 2] = ctrl.D[ku, kr_idx]

    def plant_row(i: int) -> np.ndarray:
        """Plant output i (or state derivative i) over [x_p | x_k | r | δ]."""
        row = np.zeros(n + 3)
        row[:n_p] = plant.C[i]
        row[n + 2] = plant.D[i, idist]
        return row + plant.D[i, iu] * u_row

    y_rows = np.array([plant_row(i) for i in range(len(plant.outputs))])
    xp_dot = np.zeros((n_p, n + 3))
    xp_dot[:, :n_p] = plant.A
    xp_dot[:, n + 2] = plant.B[:, idist]
    xp_dot += np.outer(plant.B[:, iu], u_row)
    ym = y_rows[m_idx]
    # Controller inputs over [x_p | x_k | r | δ]: measurements, then references.
    k_in = np.zeros((len(ctrl.inputs), n + 3))
    k_in[km_idx] = ym
    k_in[kr_idx[0], n] = 1.0
    k_in[kr_idx[1], n + 1] = 1.0
    xk_dot = np.zeros((n_k, n + 3))
    xk_dot[:, n_p:n] = ctrl.A
    xk_dot += ctrl.B @ k_in
    k_out = np.zeros((len(ctrl.outputs), n + 3))
    k_out[:, n_p:n] = ctrl.C
    k_out += ctrl.D @ k_in

    dyn = np.vstack([xp_dot, xk_dot])
    rows = {name: y_rows[i] for i, name in enumerate(plant.outputs)}
    rows.update({name: k_out[i] for i, name in enumerate(ctrl.outputs)})
    out = np.array([rows[name] for name in CLOSED_OUTPUTS])
    return StateSpaceModel(
        dyn[:, :n],
        dyn[:, n:],
        out[:, :n],
        out[:, n:],
        plant.states + ctrl.states,
        CLOSED_INPUTS,
        CLOSED_OUTPUTS,
    )


def loop_gain_model(config: Config) -> StateSpaceModel:
    """The loop broken at the motor input u: L(s) = −K(s) P(s).

    The single input is the injected u (plant side), the single output is
    minus the controller's u computed from the plant's measurements, with the
    references and the disturbance set to zero. With this sign convention the
    closed-loop characteristic equation is 1 + L(s) = 0, and the margins are
    read against the critical point −1.

    Raises
    ------
    ParameterError
        For a passive configuration (there is no loop to break).

    Examples
    --------
    >>> from scanvib.config.params import Config
    >>> from scanvib.model.linear import loop_gain_model
    >>> broken = loop_gain_model(Config())
    >>> broken.inputs, broken.outputs, broken.A.shape
    (('u_injected',), ('loop_return',), (6, 6))
    """
    if config.controller.kind == "passive":
        raise ParameterError(
            "controller.kind = 'passive' has no feedback loop; allowed: 'paper' for loop gain"
        )
    plant, ctrl = plant_model(config), controller_model(config)
    m_idx = [plant.output_index(n) for n in MEASURED]
    km_idx = [ctrl.input_index(n) for n in MEASURED]
    iu, ku = plant.input_index("u"), ctrl.output_index("u")
    n_p, n_k = plant.A.shape[0], ctrl.A.shape[0]
    Bk_m = ctrl.B[:, km_idx]
    A = np.zeros((n_p + n_k, n_p + n_k))
    A[:n_p, :n_p] = plant.A
    A[n_p:, :n_p] = Bk_m @ plant.C[m_idx]
    A[n_p:, n_p:] = ctrl.A
    B = np.concatenate([plant.B[:, iu], Bk_m @ plant.D[m_idx, iu]])[:, None]
    C = -np.concatenate([np.zeros(n_p), ctrl.C[ku]])[None, :]
    D = np.zeros((1, 1))
    return StateSpaceModel(
        A, B, C, D, plant.states + ctrl.states, ("u_injected",), ("loop_return",)
    )


def model(config: Config, which: str = "closed") -> StateSpaceModel:
    """One of the realizations by name: ``'closed'``, ``'plant'`` or ``'controller'``.

    Raises
    ------
    ParameterError
        For another ``which``, naming the allowed ones.

    Examples
    --------
    >>> from scanvib.config.params import Config
    >>> from scanvib.model.linear import model
    >>> model(Config(), "plant").outputs
    ('drive_vel', 'drive_acc', 'rel_pos', 'rel_vel', 'rel_acc')
    """
    builders = {"closed": closed_loop_model, "plant": plant_model, "controller": controller_model}
    if which not in builders:
        raise ParameterError(f"which = {which!r} is invalid; allowed: {', '.join(builders)}")
    return builders[which](config)

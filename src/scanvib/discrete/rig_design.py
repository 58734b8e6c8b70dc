"""The rig controller (``controller.kind = 'rig'``): a sampled design beyond the paper.

Why another controller: on a rig (1 kHz, MEMS accelerometers, a dead band)
the paper's Eq. (17) feeds the drive accelerometer to the motor with the gain
2β·m_t/b_t, so sensor noise becomes drive acceleration, and inside the dead
band x̃̈_s = −ẍ_t: the probe rings with the sensor noise. The rig controller
keeps the accelerometers out of the fast path. With the weights of the
``[design]`` section (:class:`scanvib.config.design_params.DesignParams`):

* **its own reference**, Eq. (10) with ω_r = ``ref_omega`` (gentler than the
  paper's ω, so the start kicks the head less):

      v̈_td = ω_r² (V_cmd − v_td) − 2ξω_r v̇_td

* **offset tracker** (``controller.offset_tracking`` = τ_b > 0; off at 0) on the
  measured relative acceleration a = ẍ_s − ẍ_t:  ḃ = (a − b)/τ_b;
* **band-pass estimator** of Eq. (11) form with T = ``estimator_time``, on a − b:

      q̇₁ = (a − b) − q₁/T,   q̇₂ = (q₁ − q₂)/T,
      ŵ = q₁ − q₂ ≈ x̃̇_s,   x̂ = T q₂ ≈ x̃_s   (band-passed);

* **PI speed loop** on the encoder with both poles of the drive model
  ẍ_t = −(c_t/m_t)ẋ_t + (b_t/m_t)u at −ω_c (ω_c = ``speed_bandwidth``), the
  rule of :func:`scanvib.discrete.baselines.pi_gains`:

      K_p = (2ω_c − c_t/m_t)/(b_t/m_t),  K_i = ω_c²/(b_t/m_t),  u̇_i = K_i (v_td − ẋ_t);

* **output**: feed-forward, PI and the virtual suspension of the head
  (K_v = ``damping``, K_x = ``centring``):

      u = (m_t/b_t)(v̇_td + (c_t/m_t) v_td) + K_p (v_td − ẋ_t) + u_i + K_v ŵ + K_x x̂

Inside the dead band the head feels no force and x̃̈_s = −ẍ_t, so through
Eq. (1) the last two terms act on the relative motion as a damper of about
(b_t/m_t)K_v 1/s and a spring of about (b_t/m_t)K_x 1/s² (through the
estimator's band-pass): they slow the head's drift across the band and pull
it back from the edges. The accelerometers reach u only through the
estimator, which rolls off their noise as 1/s above 1/T.

The state keeps the layout of :mod:`scanvib.discrete.layout` (the PI
integrator in the u_c slot, so back-calculation anti-windup and the fault
fallback work unchanged), and :func:`rig_matrices` gives the continuous
matrices that :func:`scanvib.discrete.sampled.design` discretises exactly
(ZOH), as it does the paper's: the one ``DiscreteDesign`` and
``controller_step`` serve the simulator, replay and the C export.

:func:`loop_matrix` is the continuous closed loop of such a design on the
linearised plant, with the spring engaged (f = g) or with the head free (the
inside of the dead band); the sample-rate rule and the run preflight take the
rig controller's poles from it.
"""

from __future__ import annotations

import numpy as np

from scanvib.config.params import Config
from scanvib.discrete.layout import (
    CATD,
    CBIAS,
    CQ1,
    CQ2,
    CU,
    CVTD,
    M_ACC,
    M_CMD,
    M_HEAD,
    M_VEL,
    N_CTRL,
    N_MEAS,
)

__all__ = ["closed_loop_poles", "loop_matrix", "plant_readings", "rig_matrices"]


def rig_matrices(config: Config) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Continuous (A, B, C_u, D_u) of the rig controller: ċ = A c + B m, u = C_u c + D_u m.

    Parameters
    ----------
    config : Config
        Plant (b_t/m_t, c_t/m_t), reference (ξ), ``design`` weights and
        ``controller.offset_tracking``.

    Returns
    -------
    A, B, Cu, Du : numpy.ndarray
        Shapes (N_CTRL, N_CTRL), (N_CTRL, N_MEAS), (N_CTRL,), (N_MEAS,), in the
        layout of :mod:`scanvib.discrete.layout` (module docstring for the law).

    Examples
    --------
    The reference filter's poles are −ω_r (double, ξ = 1), the estimator's −1/T:

    >>> from scanvib.config.params import PRESETS
    >>> A, B, Cu, Du = rig_matrices(PRESETS["mems"].with_values("controller", kind="rig"))
    >>> d = PRESETS["mems"].design
    >>> sorted(np.linalg.eigvals(A[3:5, 3:5]).real.round(9)) == [-d.ref_omega] * 2
    True
    >>> float(A[CQ2, CQ2]) == -1.0 / d.estimator_time
    True
    """
    p, w = config.plant, config.design
    xi, tau_b = config.reference.xi, config.controller.offset_tracking
    A, B = np.zeros((N_CTRL, N_CTRL)), np.zeros((N_CTRL, N_MEAS))
    # Reference, Eq. (10) at ω_r.
    A[CVTD, CATD] = 1.0
    A[CATD, CVTD], A[CATD, CATD], B[CATD, M_CMD] = (
        -(w.ref_omega**2),
        -2 * xi * w.ref_omega,
        w.ref_omega**2,
    )
    # a = ẍ_s − ẍ_t, the measured relative acceleration, as a row over m.
    a = np.zeros(N_MEAS)
    a[M_HEAD], a[M_ACC] = 1.0, -1.0
    if tau_b > 0.0:  # ḃ = (a − b)/τ_b, and the estimator sees a − b
        B[CBIAS], A[CBIAS, CBIAS] = a / tau_b, -1.0 / tau_b
        A[CQ1, CBIAS] = -1.0
    T = w.estimator_time
    B[CQ1], A[CQ1, CQ1] = a, -1.0 / T
    A[CQ2, CQ1], A[CQ2, CQ2] = 1.0 / T, -1.0 / T
    # PI on e = v_td − ẋ_t.
    kp = (2 * w.speed_bandwidth - p.ct_mt) / p.bt_mt
    ki = w.speed_bandwidth**2 / p.bt_mt
    A[CU, CVTD], B[CU, M_VEL] = ki, -ki
    Cu, Du = np.zeros(N_CTRL), np.zeros(N_MEAS)
    Cu[CU] = 1.0
    Cu[CVTD] = kp + p.ct_mt / p.bt_mt  # PI and feed-forward (m_t/b_t)(c_t/m_t) v_td
    Cu[CATD] = 1.0 / p.bt_mt  # feed-forward (m_t/b_t) v̇_td
    Du[M_VEL] = -kp
    # The virtual suspension: K_v ŵ + K_x x̂ with ŵ = q₁ − q₂, x̂ = T q₂.
    Cu[CQ1] += w.damping
    Cu[CQ2] += -w.damping + w.centring * T
    return A, B, Cu, Du


def plant_readings(
    config: Config, *, spring: bool = True
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The linearised plant from u to the readings m = [ẋ_t, ẍ_t, ẍ_t + x̃̈_s, 0].

    ż = A z + b u and m = C z + d u, with z = [ẋ_t, x̃_s, x̃̇_s]
    (:func:`scanvib.model.linear.plant_model`) and the speed command left at 0.
    ``spring=False`` frees the head (k_s = c_s = 0, the inside of the dead band,
    where x̃̈_s = −ẍ_t). The rig loop, its loop gain and the sampled loop of any
    design (:func:`scanvib.discrete.sample_rate.sampled_loop_matrix`) read the
    plant through it.

    Returns
    -------
    A, b, C, d : numpy.ndarray
        Shapes (3, 3), (3,), (N_MEAS, 3), (N_MEAS,); SI units.

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> A, b, C, d = plant_readings(PRESETS["paper"])
    >>> C[0].tolist(), d.tolist()  # the encoder reads ẋ_t; the accelerometers see u
    ([1.0, 0.0, 0.0], [0.0, 0.55, 0.0, 0.0])
    """
    from scanvib.model.linear import MEASURED, plant_model  # loaded when asked

    p = plant_model(config)
    iu = p.input_index("u")
    Ap, bu = p.A.copy(), p.B[:, iu].copy()
    rows = [p.output_index(k) for k in MEASURED]  # ẋ_t, ẍ_t, x̃̈_s
    Cy, dy = p.C[rows].copy(), p.D[rows, iu].copy()
    if not spring:  # x̃̈_s = −ẍ_t: drop the strip's pull from the plant and the reading
        Ap[2, 1:] = 0.0
        Cy[2, 1:] = 0.0
    C, d = np.zeros((N_MEAS, Ap.shape[0])), np.zeros(N_MEAS)
    C[:3] = [Cy[0], Cy[1], Cy[1] + Cy[2]]
    d[:3] = [dy[0], dy[1], dy[1] + dy[2]]
    return Ap, bu, C, d


def loop_matrix(
    config: Config,
    controller: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    *,
    spring: bool = True,
) -> np.ndarray:
    """The continuous closed loop of a linear controller on the linearised plant.

    States [ẋ_t, x̃_s, x̃̇_s, c]; the measurements are m = [ẋ_t, ẍ_t, ẍ_t + x̃̈_s, 0]
    (a zero speed command: the loop's own dynamics). ``spring=False`` frees
    the head (k_s = c_s = 0, the inside of the dead band, where x̃̈_s = −ẍ_t).
    States of c that only hold (a row and column of zeros: the offset tracker
    when off) are left out.

    Parameters
    ----------
    config : Config
        The plant.
    controller : (A, B, Cu, Du)
        The controller's continuous matrices (:func:`rig_matrices`).
    spring : bool
        Spring engaged (f = g) or the head free.

    Returns
    -------
    numpy.ndarray
        The loop's state matrix, 1/s.

    Examples
    --------
    With the head free the relative position is a pure integrator of x̃̇_s
    unless the controller centres it:

    >>> from scanvib.config.params import PRESETS
    >>> cfg = PRESETS["mems"].with_values("controller", kind="rig")
    >>> bool(np.max(np.linalg.eigvals(loop_matrix(cfg, rig_matrices(cfg))).real) < 0)
    True
    """
    A, B, Cu, Du = controller
    Ap, bu, Cm, mu = plant_readings(config, spring=spring)
    n, k = Ap.shape[0], A.shape[0]
    # m = Mz [z; c] + mu u
    Mz = np.zeros((N_MEAS, n + k))
    Mz[:, :n] = Cm
    # u = Cu c + Du m  ⇒  u = (Cu c + Du Mz [z; c]) / (1 − Du mu)
    u_row = Du @ Mz
    u_row[n:] += Cu
    u_row /= 1.0 - float(Du @ mu)
    m_rows = Mz + np.outer(mu, u_row)
    L = np.zeros((n + k, n + k))
    L[:n, :n] = Ap
    L[:n] += np.outer(bu, u_row)
    L[n:, n:] = A
    L[n:] += B @ m_rows
    keep = [i for i in range(n + k) if L[i].any() or L[:, i].any()]
    return L[np.ix_(keep, keep)]


def closed_loop_poles(config: Config, *, spring: bool = True) -> np.ndarray:
    """Poles (1/s) of the rig controller's continuous loop (:func:`loop_matrix`).

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> poles = closed_loop_poles(PRESETS["mems"].with_values("controller", kind="rig"))
    >>> bool(poles.real.max() < 0)
    True
    """
    return np.linalg.eigvals(loop_matrix(config, rig_matrices(config), spring=spring))

"""The one sample-rate rule of a sampled controller.

One sample-rate rule (:func:`sample_rate_rule`, :func:`check_sample_rate`), for
the simulator (:func:`scanvib.sim.preflight.preflight`, before anything is
allocated) and the C export alike: ω_max·h ≤ :data:`MAX_POLE_STEP` with ω_max
the fastest pole of the continuous closed loop, and the sampled linear loop
(:func:`sampled_loop_matrix`) of spectral radius < 1. An accelerometer slower
than the controller must pass the ω_max·h bound at its own rate. A passive
design has no loop and no rate limit; a discrete design given as such (a
baseline, an open-loop input, a design for another plant) is held to the exact
part of the rule, the spectral radius, by :func:`scanvib.sim.hybrid.run_design`.

"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.linalg import expm

from scanvib.config.params import Config
from scanvib.discrete.rig_design import closed_loop_poles, plant_readings
from scanvib.discrete.sampled import M_CMD, N_CTRL, N_MEAS, DiscreteDesign, design_discrete
from scanvib.errors import SAMPLE_RATE, ParameterError, RunRefusedError

__all__ = [
    "MAX_POLE_STEP",
    "check_sample_rate",
    "has_feedback",
    "lowest_rate",
    "plant_zoh",
    "sample_rate_rule",
    "sampled_loop_matrix",
    "sampled_loop_states",
    "sampled_rule_failure",
    "spectral_radius",
]


#: Largest accepted ω_max·h (the top of the usual ω·h = 0.1-0.6 rule of thumb).
MAX_POLE_STEP = 0.6


def plant_zoh(config: Config, period: float) -> np.ndarray:
    """e^{[[A, b_u], [0, 0]]·h} of the linearised plant (ZOH on u over one period h, s)."""
    from scanvib.model.linear import plant_model

    p = plant_model(config)
    n, iu = p.A.shape[0], p.input_index("u")
    block = np.zeros((n + 1, n + 1))
    block[:n, :n], block[:n, n] = p.A, p.B[:, iu]
    return expm(block * period)


def sampled_loop_matrix(
    config: Config, design: DiscreteDesign, delay: bool, phi: np.ndarray | None = None
) -> np.ndarray:
    """Z of the linearised sampled loop z[k+1] = Z z[k] (no saturation, no fault).

    z = [ẋ_t, x̃_s, x̃̇_s (ZOH plant, read through
    :func:`scanvib.discrete.rig_design.plant_readings`), c, the
    input held over the last interval (which the accelerometers see), the last
    output]. States of c that only hold (the offset tracker when off, u_c of a
    passive controller) are constants, not loop modes, and are left out. ``phi``
    is :func:`plant_zoh` at the design's period, if already computed.
    """
    _, _, C, d = plant_readings(config)
    n = C.shape[1]
    if phi is None:
        phi = plant_zoh(config, design.period)
    size, held, last = n + N_CTRL + 2, n + N_CTRL, n + N_CTRL + 1
    M = np.zeros((N_MEAS, size))  # the readings [ẋ_t, ẍ_t, ẍ_t + x̃̈_s, V_cmd = 0]
    M[:, :n] = C
    M[:, held] = d
    u_row = np.zeros(size)
    u_row[n : n + N_CTRL] = design.Cu
    u_row += design.Du @ M
    applied = np.eye(size)[last] if delay else u_row
    Z = np.zeros((size, size))
    Z[:n] = np.outer(phi[:n, n], applied)
    Z[:n, :n] += phi[:n, :n]
    Z[n:held, n:held] = design.Ad
    Z[n:held] += design.Bd @ M
    Z[held], Z[last] = applied, u_row
    keep = sampled_loop_states(design, n)
    return Z[np.ix_(keep, keep)]


def sampled_loop_states(design: DiscreteDesign, n_plant: int) -> list[int]:
    """Which states of the full sampled loop :func:`sampled_loop_matrix` keeps.

    The full state is [plant (``n_plant``), c (N_CTRL), held input, last output];
    a state of c that only holds (its row of A_d is the unit row, no input) is a
    constant, not a loop mode, and is left out.

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> d = design_discrete(PRESETS["mems"])  # the offset tracker is off: b̂ holds
    >>> len(sampled_loop_states(d, 3)) == 3 + N_CTRL + 2 - 1
    True
    """
    eye = np.eye(N_CTRL)
    const = {n_plant + i for i in range(N_CTRL) if np.array_equal(design.Ad[i], eye[i])
             and not design.Bd[i].any()}  # fmt: skip
    return [i for i in range(n_plant + N_CTRL + 2) if i not in const]


def has_feedback(design: DiscreteDesign) -> bool:
    """Whether the output of ``design`` depends on the plant's measurements at all.

    A passive design and an open-loop input (u from the command only) have no
    loop; their runs are decided by the plant alone.
    """
    direct = bool(np.any(design.Du[:M_CMD] != 0.0))
    via_state = bool(np.any(design.Bd[:, :M_CMD] != 0.0) and np.any(design.Cu != 0.0))
    return direct or via_state


def spectral_radius(
    config: Config, design: DiscreteDesign, delay: bool, phi: np.ndarray | None = None
) -> float:
    """Largest |eigenvalue| of :func:`sampled_loop_matrix` (< 1: the sampled loop is stable)."""
    Z = sampled_loop_matrix(config, design, delay, phi)
    return float(np.max(np.abs(np.linalg.eigvals(Z))))


def _rate_verdict(config: Config, rate: float, w_max: float) -> tuple[float, float]:
    """(ω_max·h, spectral radius) of the paper's design of ``config`` at ``rate`` Hz."""
    at = config.with_values("controller", sample_rate=rate)
    return w_max / rate, spectral_radius(at, design_discrete(at), at.controller.delay)


def lowest_rate(config: Config, w_max: float) -> float | None:
    """About the lowest f_s ≥ ω_max/0.6 at which the sampled loop is stable (None: none ≤ 100×)."""
    start = w_max / MAX_POLE_STEP
    lo, hi = None, None
    for k in range(240):
        rate = start * 1.02**k
        if _rate_verdict(config, rate, w_max)[1] < 1.0:
            hi = rate
            break
        lo = rate
    if hi is None:
        return None
    if lo is None:
        return hi
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if not _rate_verdict(config, mid, w_max)[1] < 1.0 else (lo, mid)
    return hi


def sample_rate_rule(config: Config) -> dict[str, Any]:
    """Evaluate the sample-rate rule of the paper's sampled controller (no raising).

    The rule, one for the simulator and the C export: with ω_max the largest
    |pole| of the continuous closed loop (:func:`scanvib.analysis.stability.closed_loop_poles`)
    and h = 1/``controller.sample_rate``, ω_max·h ≤ :data:`MAX_POLE_STEP` (the
    sampled controller then behaves like the continuous design that was
    analysed; the paper's ω_max = 368 rad/s needs f_s ≥ 613.7 Hz), and the
    sampled linear loop (:func:`sampled_loop_matrix`) has spectral radius < 1.

    Returns
    -------
    dict
        ``max_pole_rad_s``, ``max_pole_times_h``, ``limit``, ``min_rate_hz``
        (ω_max/0.6), ``spectral_radius``, ``spectral_radius_one_more_delay``,
        ``max_real_part`` (of the continuous loop, 1/s) and ``warning`` (text
        if one more sample of delay would destabilise the loop, else None).
    """
    from scanvib.model.linear import closed_loop_model  # linear is heavier; load it when asked

    ctrl = config.controller
    rate, delay = ctrl.sample_rate, ctrl.delay
    poles = closed_loop_poles(config) if ctrl.kind == "rig" else closed_loop_model(config).poles()
    w_max = float(max(abs(p) for p in poles))
    d = design_discrete(config)
    phi = plant_zoh(config, d.period)
    rho, rho_late = (spectral_radius(config, d, late, phi) for late in (delay, True))
    warning = (f"at {rate:g} Hz one sample of computation delay would destabilise the loop "
               f"(spectral radius {rho_late:.6g}): apply u within its sample"
               if not delay and not rho_late < 1.0 else None)  # fmt: skip
    return {"max_pole_rad_s": w_max, "max_pole_times_h": w_max * d.period,
            "limit": MAX_POLE_STEP, "min_rate_hz": w_max / MAX_POLE_STEP,
            "spectral_radius": rho, "spectral_radius_one_more_delay": rho_late,
            "max_real_part": float(max(p.real for p in poles)), "warning": warning}  # fmt: skip


def sampled_rule_failure(config: Config) -> ParameterError | None:
    """The refusal of ``controller.sample_rate`` by the rule of :func:`sample_rate_rule`, or None.

    An accelerometer sampled more slowly than the controller (``sensors.*_rate``
    below ``controller.sample_rate``) delays what the controller sees by up to
    its own period, so the ω_max·h rule applies at its rate too. Passive
    designs have no loop: any rate > 0 works (the plant's RK4 sub-steps are
    checked by :func:`scanvib.sim.preflight.preflight`). The paper's
    controller must have a stable continuous loop (checked first by
    :func:`~scanvib.sim.preflight.preflight`, a failed run rather than a refusal).
    """

    if config.controller.kind == "passive":
        return None
    rule = sample_rate_rule(config)
    rate, step, w_max = (
        config.controller.sample_rate,
        rule["max_pole_times_h"],
        rule["max_pole_rad_s"],
    )
    low = f"controller.sample_rate = {rate:g} Hz is too low for the design: "
    if step > MAX_POLE_STEP:
        return RunRefusedError(
            f"{low}fastest closed-loop pole {w_max:.4g} rad/s times h = {step:.3g} (limit "
            f"{MAX_POLE_STEP}); allowed: >= {rule['min_rate_hz']:.4g} Hz",
            SAMPLE_RATE,
        )
    sens = config.sensors
    for name in ("drive_acc_rate", "head_acc_rate"):
        own = getattr(sens, name)
        if sens.enabled and 0.0 < own < rate and w_max / own > MAX_POLE_STEP:
            # The controller sees a new reading only every 1/own s: the same rule applies.
            return RunRefusedError(
                f"sensors.{name} = {own:g} Hz is too low for the design: the controller gets "
                f"a new reading every {1.0 / own:.4g} s and the fastest closed-loop pole "
                f"{w_max:.4g} rad/s times that is {w_max / own:.3g} (limit {MAX_POLE_STEP}); "
                f"allowed: >= {rule['min_rate_hz']:.4g} Hz, or 0 (the controller's rate)",
                SAMPLE_RATE,
            )
    if not rule["spectral_radius"] < 1.0:
        lowest = lowest_rate(config, w_max)
        allowed = f">= {lowest:.4g} Hz" if lowest is not None else "a rate where it is < 1"
        return RunRefusedError(
            f"{low}the sampled loop is unstable (spectral radius "
            f"{rule['spectral_radius']:.6g}); allowed: {allowed}",
            SAMPLE_RATE,
        )
    return None


def check_sample_rate(config: Config) -> dict[str, Any]:
    """Apply the sample-rate rule (:func:`sample_rate_rule`); return its figures.

    Raises
    ------
    ParameterError
        If the continuous design is unstable (no sample rate can help) or
        ``controller.sample_rate`` is too low for it.
    """
    rule = sample_rate_rule(config)
    if not rule["max_real_part"] < 0.0:
        raise ParameterError(
            f"the design is unstable at any sample rate (closed-loop pole Re p = "
            f"{rule['max_real_part']:.4g} 1/s); allowed: Re p < 0"
        )
    refused = sampled_rule_failure(config)
    if refused is not None:
        raise refused
    return rule

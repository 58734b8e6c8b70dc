"""The ``[design]`` section: the weights of the rig controller (``controller.kind = 'rig'``).

The rig controller (:mod:`scanvib.discrete.rig_design`) is a sampled design
beyond the paper, made for a rig with noisy accelerometers and a dead band:

* it follows its own, gentler speed reference (Eq. 10 with ω = ``ref_omega``);
* a PI loop on the encoder velocity tracks it (both poles at −``speed_bandwidth``),
  with the speed feed-forward of the drive model and anti-windup;
* inside the dead band, where the head feels nothing, it gives the head a
  *virtual suspension*: the drive answers the estimated relative velocity
  (gain ``damping``) and relative position (gain ``centring``), both taken from
  the accelerometer difference through the band-pass estimator of Eq. (11)
  with time constant ``estimator_time``, after the offset tracker of
  ``controller.offset_tracking``.

``scanvib design`` chooses the weights for a rig
(:func:`scanvib.discrete.rig_design.design_weights`); ``scanvib tune`` can
search them. Every field is in SI units; the gains are in motor-input units.

Examples
--------
>>> DesignParams().speed_bandwidth > 0
True
>>> DesignParams(ref_omega=0.0)
Traceback (most recent call last):
...
scanvib.errors.ParameterError: design.ref_omega = 0.0 is out of range; allowed: a finite number > 0
"""

from __future__ import annotations

from dataclasses import dataclass

from scanvib.config.validation import Validated, num

__all__ = ["DesignParams"]


@dataclass(frozen=True)
class DesignParams(Validated):
    """Weights of the rig controller (used only with ``controller.kind = 'rig'``).

    The defaults are the weights ``scanvib design`` chooses for Table 2's plant
    with the ``mems`` sensors (:func:`scanvib.tuning.design.design_weights`), rounded.

    Attributes
    ----------
    ref_omega : float
        Natural frequency ω_r of the design's own speed reference (Eq. 10 form,
        damping ``reference.xi``), in rad/s. Lower is gentler at the start; the
        scan then lags by about 2ξ/ω_r.
    speed_bandwidth : float
        ω_c of the PI speed loop on the encoder: both closed-loop poles of the
        drive model at −ω_c, in rad/s.
    damping : float
        K_v, motor input per m/s of estimated relative velocity ŵ, in input
        units·s/m. Inside the dead band it damps the relative motion at about
        (b_t/m_t)·K_v 1/s.
    centring : float
        K_x, motor input per m of estimated relative position (T·q₂), in input
        units/m: a virtual spring of about (b_t/m_t)·K_x 1/s² inside the band.
    estimator_time : float
        Time constant T of the band-pass relative-velocity estimator (Eq. 11
        form), in s.
    """

    SECTION = "design"
    ref_omega: float = num(1.3145, "rad/s", gt=0.0, doc="ω_r, the design's speed reference")
    speed_bandwidth: float = num(3.865, "rad/s", gt=0.0, doc="ω_c, PI speed-loop poles")
    damping: float = num(0.3084, "input·s/m", doc="K_v, gain on the relative-velocity estimate")
    centring: float = num(84.24, "input/m", doc="K_x, gain on the relative-position estimate")
    estimator_time: float = num(0.04743, "s", gt=0.0, doc="T, estimator time constant")

"""The rig's sections of a configuration: actuator limits, sensors, surface, scan, faults.

They describe the hardware around the controller (and what a test injects);
:class:`scanvib.config.params.Config` holds one instance of each, beside the
plant, controller, reference and simulation sections of
:mod:`scanvib.config.params`, which re-exports them. Like those, they are
frozen, self-validating dataclasses in SI units (:mod:`scanvib.config.validation`).

Examples
--------
>>> SensorParams().enabled, ActuatorParams().u_max
(False, inf)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from scanvib.config.validation import Validated, choice, flag, integer, num

__all__ = ["ActuatorParams", "FaultParams", "ScanParams", "SensorParams", "SurfaceParams"]


@dataclass(frozen=True)
class ActuatorParams(Validated):
    """Motor input limits of the sampled controller.

    Attributes
    ----------
    u_max : float
        Saturation |u| ≤ u_max, in input units (``inf``: none).
    rate_max : float
        Rate limit |du/dt| ≤ rate_max, in input units per s (``inf``: none).
    anti_windup : bool
        Keep the controller state u_c consistent with the limited output
        (back-calculation); off shows the windup.
    """

    SECTION = "actuator"
    u_max: float = num(math.inf, "input units", gt=0.0, inf=True, doc="input saturation")
    rate_max: float = num(math.inf, "input units/s", gt=0.0, inf=True, doc="input rate limit")
    anti_windup: bool = flag(True, "back-calculation anti-windup on the controller state")


@dataclass(frozen=True)
class SensorParams(Validated):
    """The two accelerometers and the encoder (used by the sampled controller).

    With ``enabled = false`` the controller sees the true signals. Otherwise
    each accelerometer reading is (1 + scale)·a + bias + noise, clipped to
    ±range and rounded to a multiple of lsb, sampled at its own rate and held
    (``rate = 0``: every controller sample). The relative acceleration is
    head reading − drive reading, as on the rig. White noise of density σ_d
    (m/s²/√Hz) sampled at f has standard deviation σ_d·√(f/2).

    Attributes
    ----------
    enabled : bool
        Model the sensors (else ideal measurements).
    drive_acc_noise, head_acc_noise : float
        Noise density, m/s²/√Hz.
    drive_acc_bias, head_acc_bias : float
        Zero-g offset, m/s².
    drive_acc_scale, head_acc_scale : float
        Scale-factor error, as a fraction (0.03 = +3%).
    drive_acc_lsb, head_acc_lsb : float
        Quantization step, m/s² (0: none).
    drive_acc_range, head_acc_range : float
        Full-scale range ±, m/s² (inf: none).
    drive_acc_rate, head_acc_rate : float
        Sample rate, Hz (0: the controller's).
    encoder_resolution : float
        Velocity quantization of the encoder, m/s (0: none).
    seed : int
        Seed of the noise.
    calibrate_bias : bool
        Estimate and remove the accelerometer offsets at standstill first.
    calibration_time : float
        Length of the standstill calibration, s.
    """

    SECTION = "sensors"
    enabled: bool = flag(False, "model the sensors (false: ideal measurements)")
    drive_acc_noise: float = num(0.0, "m/s^2/sqrt(Hz)", ge=0.0, doc="noise density")
    head_acc_noise: float = num(0.0, "m/s^2/sqrt(Hz)", ge=0.0, doc="noise density")
    drive_acc_bias: float = num(0.0, "m/s^2", doc="zero-g offset")
    head_acc_bias: float = num(0.0, "m/s^2", doc="zero-g offset")
    drive_acc_scale: float = num(0.0, "1", gt=-1.0, doc="scale-factor error")
    head_acc_scale: float = num(0.0, "1", gt=-1.0, doc="scale-factor error")
    drive_acc_lsb: float = num(0.0, "m/s^2", ge=0.0, doc="quantization step")
    head_acc_lsb: float = num(0.0, "m/s^2", ge=0.0, doc="quantization step")
    drive_acc_range: float = num(math.inf, "m/s^2", gt=0.0, inf=True, doc="full scale ±")
    head_acc_range: float = num(math.inf, "m/s^2", gt=0.0, inf=True, doc="full scale ±")
    drive_acc_rate: float = num(0.0, "Hz", ge=0.0, doc="sample rate; 0 = controller's")
    head_acc_rate: float = num(0.0, "Hz", ge=0.0, doc="sample rate; 0 = controller's")
    encoder_resolution: float = num(0.0, "m/s", ge=0.0, doc="velocity quantization")
    seed: int = integer(0, "1", ge=0, le=2**63 - 1, doc="noise seed")
    calibrate_bias: bool = flag(True, "standstill offset calibration before the scan")
    calibration_time: float = num(0.5, "s", ge=0.0, doc="standstill calibration length")


@dataclass(frozen=True)
class SurfaceParams(Validated):
    """The plate's height profile h(x) and the contact that turns it into a force.

    Contact model: the head is pressed on the plate with a normal load N; on
    a slope h'(x) the contact normal tilts, so the plate pushes the head
    along the scan axis with -N·h'(x). Per head mass this is the disturbance
    acceleration a_d = -(N/m_s)·h'(x_s) at the head's absolute position
    x_s = x_t + x̃_s, added to f in Eq. (2).

    Attributes
    ----------
    profile : {'none', 'sine', 'random', 'bumps', 'file'}
        Kind of profile.
    normal_load : float
        N/m_s, normal load over head mass, m/s².
    amplitude, wavelength : float
        ``sine``: h = amplitude·sin(2πx/wavelength), m.
    rms, correlation_length : float
        ``random``: Gaussian profile with this RMS height and a Gaussian
        autocorrelation of this length, m (seeded).
    bump_height, bump_width, bump_spacing : float
        ``bumps``: raised-cosine weld seams of this height and width every
        ``bump_spacing``, m.
    step_height : float
        ``bumps``: a smoothed step of this height at each seam's centre, m.
    length : float
        Length of plate the profile covers, m.
    file : str
        ``file``: CSV with header ``x,h`` in metres, sorted by x.
    seed : int
        Seed of the ``random`` profile.
    """

    SECTION = "surface"
    profile: str = choice("none", ("none", "sine", "random", "bumps", "file"), "height profile")
    normal_load: float = num(9.81, "m/s^2", ge=0.0, doc="normal load / head mass")
    amplitude: float = num(20e-6, "m", ge=0.0, doc="sine amplitude")
    wavelength: float = num(5e-3, "m", gt=0.0, doc="sine wavelength")
    rms: float = num(10e-6, "m", ge=0.0, doc="random profile RMS height")
    correlation_length: float = num(2e-3, "m", gt=0.0, doc="random profile correlation length")
    bump_height: float = num(50e-6, "m", ge=0.0, doc="weld-seam height")
    bump_width: float = num(4e-3, "m", gt=0.0, doc="weld-seam width")
    bump_spacing: float = num(40e-3, "m", gt=0.0, doc="weld-seam spacing")
    step_height: float = num(0.0, "m", doc="step at each seam")
    length: float = num(1.0, "m", gt=0.0, doc="plate length covered by the profile")
    file: str = field(default="", metadata={"kind": "text", "doc": "CSV x,h (m) for 'file'"})
    seed: int = integer(0, "1", ge=0, doc="seed of the random profile")


@dataclass(frozen=True)
class ScanParams(Validated):
    """The motion: one speed step (the paper) or a raster scan job.

    A raster line is a forward pass of ``line_length`` at V_d, a dwell (the
    step-over happens on the other axis), a return pass at ``return_speed``
    and a dwell, repeated ``lines`` times. The speed command steps between
    these values and the reference filter of Eq. (10) smooths each step.

    Attributes
    ----------
    pattern : {'step', 'raster'}
        ``step``: the paper's constant V_d. ``raster``: the scan job.
    lines : int
        Number of raster lines.
    line_length : float
        Length of each pass, m.
    dwell : float
        Pause at each end (step-over), s.
    return_speed : float
        Speed of the return pass, m/s (0: same as V_d).
    """

    SECTION = "scan"
    pattern: str = choice("step", ("step", "raster"), "motion pattern")
    lines: int = integer(3, "1", ge=1, doc="raster lines")
    line_length: float = num(0.05, "m", gt=0.0, doc="pass length")
    dwell: float = num(0.3, "s", ge=0.0, doc="pause at each end")
    return_speed: float = num(0.0, "m/s", ge=0.0, doc="return speed; 0 = V_d")


@dataclass(frozen=True)
class FaultParams(Validated):
    """An injected sensor fault, to test the controller's fallback.

    Attributes
    ----------
    kind : {'none', 'dropout', 'nan', 'stuck', 'spike'}
        ``dropout``: every other sample is missing (passed as NaN);
        ``nan``: the sensor reads NaN; ``stuck``: the reading freezes at its
        value at ``start``; ``spike``: one sample at ``start`` is off by
        ``magnitude``.
    signal : {'drive_acc', 'head_acc', 'drive_vel'}
        Which measurement fails.
    start, duration : float
        When, and for how long, in s.
    magnitude : float
        Size of a spike, in the signal's unit.
    """

    SECTION = "faults"
    kind: str = choice("none", ("none", "dropout", "nan", "stuck", "spike"), "injected fault")
    signal: str = choice("head_acc", ("drive_acc", "head_acc", "drive_vel"), "failing signal")
    start: float = num(1.5, "s", ge=0.0, doc="fault start")
    duration: float = num(0.1, "s", ge=0.0, doc="fault length")
    magnitude: float = num(50.0, "signal unit", doc="spike size")

"""Parameters: frozen, self-validating dataclasses in SI units.

The model appears only through the mass-normalised ratios of Table 2 of the
paper, so the plant parameters are those ratios. Every field carries its unit
and allowed range in its metadata (see :mod:`scanvib.config.validation`); validation
happens on construction and raises :class:`~scanvib.errors.ParameterError`
with a one-line message that names the field, the value and the allowed range.

The configuration file (TOML) has one section per dataclass; the keys are the
field names below and in :mod:`scanvib.config.rig_params` (the actuator,
sensors, surface, scan and faults sections, re-exported here).
:data:`PRESETS` holds the named configurations.

Examples
--------
>>> sorted(PRESETS)
['mems', 'paper']
>>> PRESETS["mems"].controller.sample_rate, PRESETS["paper"].controller.sample_rate
(1000.0, 0.0)
"""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, field, fields, replace
from typing import Any

from scanvib.config.design_params import DesignParams
from scanvib.config.rig_params import (
    ActuatorParams,
    FaultParams,
    ScanParams,
    SensorParams,
    SurfaceParams,
)
from scanvib.config.validation import MATCHED, Validated, choice, flag, integer, num
from scanvib.config.validation import coerce_value as coerce_value  # re-export
from scanvib.errors import ParameterError

__all__ = [
    "MATCHED",
    "MEMS_SENSORS",
    "PRESETS",
    "SECTIONS",
    "ActuatorParams",
    "Config",
    "ControllerParams",
    "DesignParams",
    "FaultParams",
    "PlantParams",
    "ReferenceParams",
    "ScanParams",
    "SensorParams",
    "SimulationParams",
    "SurfaceParams",
    "coerce_value",
    "section_fields",
]


@dataclass(frozen=True)
class PlantParams(Validated):
    """Plant of Eqs. (1)-(3): drive unit, elastic strip and dead zone.

    Attributes
    ----------
    bt_mt : float
        Motor gain over drive mass, b_t/m_t, in m/s² per unit input.
    ct_mt : float
        Drive viscous damping over drive mass, c_t/m_t, in 1/s.
    ks_ms : float
        Strip stiffness over head mass, k_s/m_s, in 1/s² (rad²/s²).
    cs_ms : float
        Strip damping over head mass, c_s/m_s, in 1/s.
    d : float
        Dead-zone half width on the head acceleration (contact friction), in m/s².
    linear : bool
        Use the linearised model f = g (Eqs. 4-5); overrides ``friction``.
    friction : {'deadzone', 'coulomb', 'viscous_coulomb'}
        Contact friction law on the head. ``deadzone`` is the paper's Eq. (3)
        with half width ``d``. ``coulomb`` is stick-slip against the plate
        (Karnopp): sticking while the head's absolute speed is below
        ``stick_velocity`` and the spring force is below ``friction_static``,
        else a kinetic force ``friction_coulomb`` opposing the motion.
        ``viscous_coulomb`` adds ``friction_viscous`` times the head speed.
    friction_static, friction_coulomb : float
        Break-away and kinetic friction over head mass, in m/s².
    friction_viscous : float
        Viscous friction over head mass, in 1/s.
    stick_velocity : float
        Karnopp stick band on the head's absolute speed, in m/s.
    """

    SECTION = "plant"
    bt_mt: float = num(0.55, "m/s^2 per unit u", gt=0.0, doc="b_t/m_t, motor gain / drive mass")
    ct_mt: float = num(0.55, "1/s", ge=0.0, doc="c_t/m_t, drive damping / drive mass")
    ks_ms: float = num(2518.0, "1/s^2", gt=0.0, doc="k_s/m_s, strip stiffness / head mass")
    cs_ms: float = num(1.88, "1/s", ge=0.0, doc="c_s/m_s, strip damping / head mass")
    d: float = num(0.9, "m/s^2", ge=0.0, doc="dead-zone half width (contact friction)")
    linear: bool = flag(False, "use the linearised plant f = g (no friction)")
    friction: str = choice(
        "deadzone", ("deadzone", "coulomb", "viscous_coulomb"), "contact friction law"
    )
    friction_static: float = num(0.9, "m/s^2", ge=0.0, doc="break-away friction / head mass")
    friction_coulomb: float = num(0.7, "m/s^2", ge=0.0, doc="kinetic friction / head mass")
    friction_viscous: float = num(0.0, "1/s", ge=0.0, doc="viscous friction / head mass")
    stick_velocity: float = num(1e-4, "m/s", gt=0.0, doc="Karnopp stick band on head speed")


@dataclass(frozen=True)
class ControllerParams(Validated):
    """Oscillation-suppression controller, Eqs. (9)-(12) and (17).

    Attributes
    ----------
    kind : {'paper', 'passive', 'rig'}
        ``paper``: the dynamic output feedback of Eq. (17). ``passive``: a
        constant motor input. ``rig``: the sampled rig controller beyond the
        paper, with the weights of the ``[design]`` section
        (:mod:`scanvib.config.design_params`; ``scanvib design`` writes one).
    alpha : float
        Virtual damping gain α of Eq. (6), in 1/s.
    beta : float
        Controller gain β of Eq. (17), in 1/s.
    T : float
        Time constant of the relative-velocity estimator of Eq. (11), in s.
    feedforward : bool
        Add u_ff = (m_t/b_t)(v̇_td + (c_t/m_t) v_td), which removes the
        steady-state speed error of Eq. (17) (beyond the paper; off by default).
    passive_input : float or None
        Constant input of the passive run; ``None`` (TOML ``"matched"``) means
        velocity-matched, u = (c_t/b_t) V_d.
    sample_rate : float
        Controller sample rate f_s, in Hz; 0 means continuous (Eq. 17 as an ODE).
    delay : bool
        With a sample rate, apply each output one sample late (computation delay).
    spike_threshold : float
        Sensor-fault detection: an accelerometer reading that jumps more than
        this from the last good one is a fault, in m/s² (inf: off).
    stuck_samples : int
        An accelerometer reading repeated exactly this many samples is stuck
        (0: off; leave off with ideal sensors, whose readings can repeat).
    recover_samples : int
        Healthy samples in a row that end the fault fallback.
    offset_tracking : float
        Sampled controller, beyond the paper: time constant τ_b of a slow
        tracker of the offset of the measured relative acceleration, which the
        estimator subtracts (a high-pass τ_b s/(τ_b s + 1) ahead of Eq. 11),
        in s; 0 is off. Through the estimator's DC gain αT² an offset δ in
        x̃̈_s shifts the drive speed by αT²δ; the tracker removes that.
    """

    SECTION = "controller"
    kind: str = choice(
        "paper",
        ("paper", "passive", "rig"),
        "paper = Eq. (17), passive = constant u, rig = the [design] controller",
    )
    alpha: float = num(60.0, "1/s", ge=0.0, doc="α, virtual damping gain (Eq. 6)")
    beta: float = num(160.0, "1/s", gt=0.0, doc="β, controller gain (Eq. 17)")
    T: float = num(0.1, "s", gt=0.0, doc="T, estimator time constant (Eq. 11)")
    feedforward: bool = flag(False, "add the speed feed-forward u_ff (beyond the paper)")
    passive_input: float | None = field(
        default=None,
        metadata={
            "kind": "optional_float",
            "unit": "input units",
            "doc": "constant u of the passive run; 'matched' = (c_t/b_t) V_d",
        },
    )
    sample_rate: float = num(0.0, "Hz", ge=0.0, doc="controller sample rate; 0 = continuous")
    delay: bool = flag(False, "one sample of computation delay (sampled controller)")
    spike_threshold: float = num(
        math.inf, "m/s^2", gt=0.0, inf=True, doc="accelerometer jump that flags a fault"
    )
    stuck_samples: int = integer(0, "samples", ge=0, doc="repeats that flag a stuck sensor; 0 off")
    recover_samples: int = integer(10, "samples", ge=1, doc="healthy samples that end a fault")
    offset_tracking: float = num(
        0.0, "s", ge=0.0, doc="time constant of the x̃̈_s offset tracker; 0 = off"
    )

    @property
    def error_alpha(self) -> float:
        """α of the recorded error signals x̃̇_t, x̃̈_t (Eqs. 9, 12), in 1/s.

        The controller's α, except for the rig controller, which has no virtual
        damping term: 0, so the records are the plain tracking errors ẋ_t − v_td
        and ẍ_t − v̇_td.
        """
        return 0.0 if self.kind == "rig" else self.alpha

    def to_dict(self) -> dict[str, Any]:
        out = super().to_dict()
        if out["passive_input"] is None:
            out["passive_input"] = MATCHED
        return out


@dataclass(frozen=True)
class ReferenceParams(Validated):
    """Second-order speed reference of Eq. (10).

    Attributes
    ----------
    omega : float
        Natural frequency ω of the reference filter, in rad/s.
    xi : float
        Damping ratio ξ of the reference filter (dimensionless, any ξ > 0).
    speed : float
        Final scanning speed V_d, in m/s (a step at t = 0).
    """

    SECTION = "reference"
    omega: float = num(11.0, "rad/s", gt=0.0, doc="ω, reference natural frequency")
    xi: float = num(1.0, "1", gt=0.0, doc="ξ, reference damping ratio")
    speed: float = num(0.05, "m/s", gt=0.0, doc="V_d, final scanning speed")


@dataclass(frozen=True)
class SimulationParams(Validated):
    """Time grid, solver and scan window.

    Attributes
    ----------
    duration : float
        Simulated time, in s.
    dt : float
        Fixed step of the compiled RK4 kernel, and the output sample interval
        times ``save_every``, in s.
    solver : {'rk4', 'reference'}
        ``rk4``: compiled fixed-step kernel. ``reference``: SciPy ``solve_ivp``
        (DOP853) at ``reference_rtol``, for cross-checks.
    window_start : float
        Start of the scan window over which vibration metrics are taken, in s.
    save_every : int
        Keep every n-th step in the output (n ≥ 1).
    reference_rtol : float
        Relative tolerance of the reference solver.
    divergence_bound : float
        A run stops with an error when any state exceeds this magnitude.
    """

    SECTION = "simulation"
    duration: float = num(3.0, "s", gt=0.0, doc="simulated time")
    dt: float = num(1.0e-4, "s", gt=0.0, doc="fixed step of the rk4 kernel")
    solver: str = choice("rk4", ("rk4", "reference"), "rk4 = compiled kernel, reference = DOP853")
    window_start: float = num(1.0, "s", ge=0.0, doc="start of the scan window for metrics")
    save_every: int = integer(1, "steps", ge=1, doc="output every n-th step")
    reference_rtol: float = num(1e-10, "1", gt=0.0, le=1e-3, doc="rtol of the reference solver")
    divergence_bound: float = num(1e6, "SI", gt=0.0, doc="|state| bound that flags divergence")

    def _check(self) -> None:
        if self.dt > self.duration:
            raise ParameterError(
                f"simulation.dt = {self.dt!r} is out of range; "
                f"allowed: <= simulation.duration = {self.duration!r}"
            )
        if self.window_start >= self.duration:
            raise ParameterError(
                f"simulation.duration = {self.duration:g} s leaves no scan window: the metrics "
                f"window starts at simulation.window_start = {self.window_start:g} s; allowed: "
                f"simulation.duration > {self.window_start:g} s, or a simulation.window_start "
                f"below {self.duration:g} s"
            )

    @property
    def n_steps(self) -> int:
        """Number of fixed steps, ``round(duration / dt)``; the run ends at ``n_steps * dt``."""
        return max(1, round(self.duration / self.dt))


@dataclass(frozen=True)
class Config:
    """A complete scanvib configuration: one instance of each section.

    Every section is a frozen dataclass whose fields are validated on
    construction (units in ``docs/model.md``); ``Config`` adds the rules that
    span sections. A configuration is never changed in place:
    :meth:`with_values` returns a validated copy.

    Examples
    --------
    >>> config = Config()  # the paper's Section 4 design, as PRESETS["paper"]
    >>> config.controller.alpha, config.controller.beta, config.controller.T
    (60.0, 160.0, 0.1)
    >>> faster = config.with_values("controller", beta=320.0)
    >>> faster.controller.beta, config.controller.beta
    (320.0, 160.0)
    >>> config.to_dict()["plant"]["ks_ms"]
    2518.0
    >>> config.with_values("surface", profile="random")
    Traceback (most recent call last):
    ...
    scanvib.errors.ParameterError: surface.profile = 'random' needs a sampled controller; ...
    """

    plant: PlantParams = field(default_factory=PlantParams)
    controller: ControllerParams = field(default_factory=ControllerParams)
    design: DesignParams = field(default_factory=DesignParams)
    reference: ReferenceParams = field(default_factory=ReferenceParams)
    simulation: SimulationParams = field(default_factory=SimulationParams)
    actuator: ActuatorParams = field(default_factory=ActuatorParams)
    sensors: SensorParams = field(default_factory=SensorParams)
    surface: SurfaceParams = field(default_factory=SurfaceParams)
    scan: ScanParams = field(default_factory=ScanParams)
    faults: FaultParams = field(default_factory=FaultParams)

    def __post_init__(self) -> None:
        f, duration = self.faults, self.simulation.duration
        if f.kind != "none" and f.start >= duration:
            raise ParameterError(
                f"faults.start = {f.start:g} s is out of range: the run ends at "
                f"simulation.duration = {duration:g} s, so the fault would never act; "
                f"allowed: faults.start < {duration:g} s"
            )
        if self.controller.sample_rate > 0:
            self._check_encoder()
            return
        if self.controller.kind == "rig":
            raise ParameterError(
                "controller.kind = 'rig' is a sampled design and needs a sampled controller; "
                "allowed: controller.sample_rate > 0 (e.g. 1000)"
            )
        rig = {
            "sensors.enabled": self.sensors.enabled,
            "surface.profile": self.surface.profile != "none",
            "scan.pattern": self.scan.pattern != "step",
            "faults.kind": self.faults.kind != "none",
            "actuator.u_max": math.isfinite(self.actuator.u_max),
            "actuator.rate_max": math.isfinite(self.actuator.rate_max),
        }
        for key, used in rig.items():
            if used:
                section, name = key.split(".")
                value = getattr(getattr(self, section), name)
                raise ParameterError(
                    f"{key} = {value!r} needs a sampled controller; "
                    "allowed: controller.sample_rate > 0 (e.g. 1000)"
                )

    def _check_encoder(self) -> None:
        """Refuse an encoder whose every count step is a spike to the fault monitor.

        The monitor flags a speed reading that moves more than
        ``spike_threshold / sample_rate`` from the last good one (an acceleration
        of ``spike_threshold`` for one sample), so an encoder count at least that
        coarse would keep the controller in its fault fallback.
        """
        c, s = self.controller, self.sensors
        reach = c.spike_threshold / c.sample_rate
        if s.enabled and s.encoder_resolution >= reach:
            raise ParameterError(
                f"sensors.encoder_resolution = {s.encoder_resolution:g} m/s is too coarse for "
                f"the fault monitor: one count step is a spike at controller.spike_threshold = "
                f"{c.spike_threshold:g} m/s^2 and controller.sample_rate = {c.sample_rate:g} Hz; "
                f"allowed: < spike_threshold / sample_rate = {reach:g} m/s"
            )

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """Nested dict ``{section: {key: value}}`` (TOML/JSON ready)."""
        return {name: getattr(self, name).to_dict() for name in SECTIONS}

    def with_values(self, section: str, **values: Any) -> Config:
        """A copy with some keys of one section replaced (validated).

        Examples
        --------
        >>> Config().with_values("simulation", duration=2.0).simulation.duration
        2.0
        """
        sub = getattr(self, section)
        return replace(self, **{section: replace(sub, **values)})

    @property
    def passive_input(self) -> float:
        """The constant input of a passive run, in input units."""
        c, p, r = self.controller, self.plant, self.reference
        return c.passive_input if c.passive_input is not None else p.ct_mt / p.bt_mt * r.speed


#: Section name → dataclass, in TOML order.
SECTIONS: dict[str, type[Validated]] = {
    "plant": PlantParams,
    "controller": ControllerParams,
    "design": DesignParams,
    "reference": ReferenceParams,
    "simulation": SimulationParams,
    "actuator": ActuatorParams,
    "sensors": SensorParams,
    "surface": SurfaceParams,
    "scan": ScanParams,
    "faults": FaultParams,
}


def section_fields(section: str) -> dict[str, dict[str, Any]]:
    """Field name → metadata for one section (with its default under ``default``)."""
    out = {}
    for f in fields(SECTIONS[section]):  # type: ignore[arg-type]
        meta = dict(f.metadata)
        meta["default"] = None if f.default is MISSING else f.default
        out[f.name] = meta
    return out


#: Low-cost MEMS accelerometers and a servo encoder (see docs/sensors.md for sources):
#: an MPU-6050-class part at ±2 g, 16 bit, 400 µg/√Hz, ±50 mg zero-g offset,
#: ±3 % sensitivity tolerance, 1 kHz output rate; a 17-bit encoder on a 5 mm lead.
MEMS_SENSORS = SensorParams(
    enabled=True,
    drive_acc_noise=400e-6 * 9.80665,
    head_acc_noise=400e-6 * 9.80665,
    drive_acc_bias=0.050 * 9.80665,
    head_acc_bias=-0.050 * 9.80665,
    drive_acc_scale=0.03,
    head_acc_scale=-0.03,
    drive_acc_lsb=2 * 9.80665 / 32768,
    head_acc_lsb=2 * 9.80665 / 32768,
    drive_acc_range=2 * 9.80665,
    head_acc_range=2 * 9.80665,
    drive_acc_rate=1000.0,
    head_acc_rate=1000.0,
    encoder_resolution=5e-3 / 2**17 * 1000.0,
)

#: Named presets. ``paper`` is Table 2 with the design of Section 4 (β = 160);
#: ``mems`` is the same design sampled at 1 kHz with the MEMS sensors above.
PRESETS: dict[str, Config] = {
    "paper": Config(),
    "mems": Config(
        controller=ControllerParams(sample_rate=1000.0, spike_threshold=10.0, stuck_samples=25),
        sensors=MEMS_SENSORS,
    ),
}

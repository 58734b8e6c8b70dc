"""One design's linear analysis as one object: :func:`analyze` → :class:`Analysis`.

:func:`analyze` gathers every quantity of :mod:`scanvib.analysis.stability`,
:mod:`scanvib.analysis.maps` and :mod:`scanvib.analysis.theorem1`: the
closed-loop poles, the paper's G_s and its Routh-Hurwitz conditions, A_z, the
error dynamics, Theorem 1, the margins and the distance to instability along
each gain. The result is a frozen :class:`Analysis`; :meth:`Analysis.to_dict`
is the JSON of ``scanvib analyze``, :meth:`Analysis.plot` draws the poles and
:meth:`Analysis.write` the files of ``scanvib analyze --out``
(:mod:`scanvib.analysis.outputs`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from scanvib.analysis.limit_cycles import METHODS, LimitCyclePrediction, predict_limit_cycle
from scanvib.analysis.maps import Grid, StabilityMap, stability_boundaries
from scanvib.analysis.outputs import report_markdown, write_outputs
from scanvib.analysis.stability import (
    Margins,
    Pole,
    RouthVerdict,
    a_z,
    closed_loop_poles,
    dominant_pole,
    error_dynamics,
    gs_coefficients,
    gs_poles,
    gs_routh,
    is_hurwitz,
    stability_margins,
)
from scanvib.analysis.theorem1 import DEFAULT_BETA_RANGE, Theorem1Result, theorem1
from scanvib.config.params import Config
from scanvib.errors import ParameterError
from scanvib.model.linear import controller_model, plant_model

__all__ = [
    "ANALYSIS_RANGE",
    "MODEL",
    "Analysis",
    "analyze",
    "report_markdown",
    "write_outputs",
]

#: Magnitudes of the model's parameters whose products the analysis can form in floating point.
ANALYSIS_RANGE = (1e-9, 1e9)
#: What the analysis linearises (the ``model`` entry of the JSON).
MODEL = "linearised loop, Eqs. (1), (2), (5), (10)-(12), (17) with f = g (no dead zone)"


def _pairs(values: np.ndarray) -> list[list[float]]:
    return [[float(v.real), float(v.imag)] for v in np.asarray(values, dtype=complex)]


@dataclass(frozen=True, eq=False)
class Analysis:
    """Every linear-analysis quantity of one design (:func:`analyze`).

    Poles and frequencies are in rad/s, phases in degrees, times in s. Two
    analyses compare by identity (they hold arrays); compare their
    :meth:`to_dict` instead.

    Attributes
    ----------
    config : Config
        The design analysed.
    poles : tuple of Pole
        Poles of the linearised closed loop, most negative real part first.
    gs_coefficients : dict
        A₁..A₄ of the quartic of G_s (Eq. 14).
    gs_poles : numpy.ndarray
        Poles of G_s.
    routh_hurwitz : RouthVerdict
        The exact Routh-Hurwitz conditions of that quartic.
    a_z : numpy.ndarray
        A_z of Eq. (16) (4×4); ``a_z_hurwitz`` and ``a_z_eigenvalues`` go with it.
    a_z_hurwitz : bool
        Whether every eigenvalue of A_z has a negative real part.
    a_z_eigenvalues : numpy.ndarray
        The eigenvalues of A_z.
    A_beta, B_beta : numpy.ndarray
        The error dynamics of Eq. (21); ``B_beta_eigenvalues`` of B_β.
    B_beta_eigenvalues : numpy.ndarray
        The eigenvalues of B_β.
    theorem1 : Theorem1Result
        Theorem 1's sufficient conditions (Eq. 22).
    margins : Margins or None
        Gain, phase, delay and modulus margins of the loop broken at u (None
        for a passive design, which has no loop).
    stability_boundaries : dict or None
        Per gain, the nearest unstable value below and above the design (None
        for an unstable or passive design).
    plant_poles, controller_poles : numpy.ndarray
        Open-loop poles of the plant and of the paper's controller.
    limit_cycle : LimitCyclePrediction or None
        The dead-zone loop's limit cycle (:mod:`scanvib.analysis.limit_cycles`;
        None: not asked for).

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> a = analyze(PRESETS["paper"])
    >>> a.stable, len(a.poles), round(a.dominant_pole.value.real, 3)
    (True, 6, -7.061)
    >>> a.to_dict()["gs_stable"] == a.routh_hurwitz.holds
    True
    """

    config: Config
    poles: tuple[Pole, ...]
    gs_coefficients: dict[str, float]
    gs_poles: np.ndarray
    routh_hurwitz: RouthVerdict
    a_z: np.ndarray
    a_z_hurwitz: bool
    a_z_eigenvalues: np.ndarray
    A_beta: np.ndarray
    B_beta: np.ndarray
    B_beta_eigenvalues: np.ndarray
    theorem1: Theorem1Result
    margins: Margins | None
    stability_boundaries: dict[str, dict[str, float | None]] | None
    plant_poles: np.ndarray
    controller_poles: np.ndarray
    limit_cycle: LimitCyclePrediction | None = None

    @property
    def kind(self) -> str:
        """The controller kind of the design (``paper`` or ``passive``)."""
        return self.config.controller.kind

    @property
    def max_real_part(self) -> float:
        """Largest real part of the closed-loop poles, in 1/s."""
        return max(p.value.real for p in self.poles)

    @property
    def stable(self) -> bool:
        """Exact verdict: every closed-loop pole strictly in the left half plane."""
        return bool(self.max_real_part < 0.0)

    @property
    def dominant_pole(self) -> Pole:
        """The slowest closed-loop pole (largest real part; of a pair, Im ≥ 0)."""
        return dominant_pole(list(self.poles))

    @property
    def gs_stable(self) -> bool:
        """Whether G_s is stable (its Routh-Hurwitz conditions hold)."""
        return self.routh_hurwitz.holds

    def to_dict(self) -> dict[str, Any]:
        """The JSON-ready form: the document ``scanvib analyze`` prints (before provenance).

        Keys: ``kind``, ``model``, ``stable``, ``max_real_part``,
        ``closed_loop_poles`` ([re, im] pairs, rad/s), ``poles`` (with damping
        and natural frequency), ``dominant_pole``, ``gs_coefficients``
        {A1..A4}, ``gs_poles``, ``gs_stable``, ``routh_hurwitz``, ``a_z``,
        ``error_dynamics``, ``theorem1``, ``margins`` (null for a passive
        design), ``stability_boundaries``, ``open_loop_poles``, ``limit_cycle``
        (:meth:`scanvib.analysis.limit_cycles.LimitCyclePrediction.to_dict`; null
        when not asked for), ``units``.
        """
        dom = self.dominant_pole
        dom_dict = dom.to_dict()
        dom_dict["time_constant_s"] = -1.0 / dom.value.real if dom.value.real < 0 else math.inf
        return {
            "kind": self.kind,
            "model": MODEL,
            "stable": self.stable,
            "max_real_part": self.max_real_part,
            "closed_loop_poles": _pairs(np.array([p.value for p in self.poles])),
            "poles": [p.to_dict() for p in self.poles],
            "dominant_pole": dom_dict,
            "gs_coefficients": self.gs_coefficients,
            "gs_poles": _pairs(self.gs_poles),
            "gs_stable": self.gs_stable,
            "routh_hurwitz": self.routh_hurwitz.to_dict(),
            "a_z": {
                "matrix": self.a_z.tolist(),
                "hurwitz": self.a_z_hurwitz,
                "eigenvalues": _pairs(self.a_z_eigenvalues),
            },
            "error_dynamics": {
                "A_beta": self.A_beta.tolist(),
                "B_beta": self.B_beta.tolist(),
                "B_beta_eigenvalues": _pairs(self.B_beta_eigenvalues),
            },
            "theorem1": self.theorem1.to_dict(),
            "margins": None if self.margins is None else self.margins.to_dict(),
            "stability_boundaries": self.stability_boundaries,
            "open_loop_poles": {
                "plant": _pairs(self.plant_poles),
                "controller": _pairs(self.controller_poles),
            },
            "limit_cycle": None if self.limit_cycle is None else self.limit_cycle.to_dict(),
            "units": "poles and frequencies in rad/s, phases in degrees, time in s",
        }

    def plot(self, ax: Any = None) -> Any:
        """Draw the poles in the complex plane; returns the matplotlib ``Axes``.

        Closed-loop poles as crosses, the plant's open-loop poles as circles,
        the imaginary axis (the stability boundary) dashed. matplotlib is
        imported here, not with scanvib.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Where to draw (default: a new figure).

        Examples
        --------
        >>> from scanvib.config.params import PRESETS
        >>> ax = analyze(PRESETS["paper"]).plot()
        >>> [line.get_label() for line in ax.get_lines()][:2]
        ['closed loop', 'plant (open loop)']
        >>> import matplotlib.pyplot as plt; plt.close(ax.figure)
        """
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(6.0, 4.5), layout="constrained")
        closed = np.array([p.value for p in self.poles])
        ax.plot(closed.real, closed.imag, "x", markersize=9, label="closed loop")
        ax.plot(self.plant_poles.real, self.plant_poles.imag, "o", fillstyle="none",
                label="plant (open loop)")  # fmt: skip
        ax.axvline(0.0, color="0.5", linestyle="--", linewidth=0.8)
        verdict = "stable" if self.stable else "UNSTABLE"
        ax.set_title(f"poles of the linearised loop ({verdict}, max Re p = "
                     f"{self.max_real_part:.4g} 1/s)")  # fmt: skip
        ax.set_xlabel("Re p  [1/s]")
        ax.set_ylabel("Im p  [rad/s]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best")
        return ax

    def write(
        self, out: str | Path, grids: Mapping[str, Grid] | None = None
    ) -> tuple[list[Path], list[StabilityMap]]:
        """Write the stability maps, Bode plots and ``analysis.md`` into the folder ``out``.

        ``analysis.md`` ends with the limit-cycle section when there is a prediction.

        ``grids`` are the ``alpha``, ``T`` and ``beta`` axes of the maps (default:
        :func:`scanvib.analysis.maps.default_grids`). Returns the files and the
        maps (:func:`scanvib.analysis.outputs.write_outputs`).
        """
        # The limit-cycle section, when there is a prediction, closes analysis.md.
        appendix = "" if self.limit_cycle is None else self.limit_cycle.markdown()
        return write_outputs(self.config, self.to_dict(), out, grids, appendix=appendix)


def _extreme_field(config: Config) -> tuple[str, float] | None:
    """The plant, controller or reference value furthest outside :data:`ANALYSIS_RANGE`."""
    lo, hi = ANALYSIS_RANGE
    worst, where = 0.0, None
    for section in ("plant", "controller", "reference"):
        for key, value in getattr(config, section).to_dict().items():
            if isinstance(value, bool) or not isinstance(value, int | float) or value == 0:
                continue
            size = abs(float(value))
            if not math.isfinite(size):
                continue
            off = max(math.log10(size / hi), math.log10(lo / size), 0.0)
            if off > worst:
                worst, where = off, (f"{section}.{key}", float(value))
    return where


def analyze(
    config: Config,
    *,
    beta_range: tuple[float, float] = DEFAULT_BETA_RANGE,
    Q_beta: Any = None,
    Q_z: Any = None,
    limit_cycle: str = "orbit",
) -> Analysis:
    """The linear analysis of one design: poles, G_s, Routh-Hurwitz, margins, Theorem 1.

    Parameters
    ----------
    config : Config
        The design (plant, controller, reference).
    beta_range : (float, float)
        Search range of the smallest β satisfying Theorem 1, in 1/s
        (:func:`scanvib.analysis.theorem1.check_beta_range`).
    Q_beta, Q_z : array_like, optional
        Theorem 1's Lyapunov weights (2×2 and 4×4, symmetric positive
        definite; a scalar q means q·I). Default: identity.
    limit_cycle : {'orbit', 'df', 'off'}
        The limit-cycle prediction (:func:`scanvib.analysis.limit_cycles.predict_limit_cycle`):
        ``orbit`` (describing function and orbit searches, at most 3 × 60 s of orbit
        time, 0.1-1 s), ``df`` (describing function only, milliseconds) or
        ``off``.

    Returns
    -------
    Analysis

    Raises
    ------
    ParameterError
        For an invalid weight or range (naming it), or when the design's
        numbers are beyond what the analysis can compute in double precision
        (a value far outside :data:`ANALYSIS_RANGE`), naming the field.

    Examples
    --------
    >>> import numpy as np
    >>> from scanvib.config.params import PRESETS
    >>> from scanvib.model.linear import closed_loop_model
    >>> a = analyze(PRESETS["paper"], Q_beta=2.0)
    >>> a.stable, a.theorem1.holds
    (True, False)
    >>> poles = np.sort_complex(np.array([p.value for p in a.poles]))
    >>> bool(np.allclose(poles, np.sort_complex(np.linalg.eigvals(closed_loop_model(a.config).A))))
    True
    """
    if limit_cycle not in (*METHODS, "off"):
        raise ParameterError(
            f"limit_cycle = {limit_cycle!r} is unknown; allowed: {', '.join((*METHODS, 'off'))}"
        )
    try:
        done = _analyze(config, beta_range=beta_range, Q_beta=Q_beta, Q_z=Q_z)
        if limit_cycle == "off":
            return done
        return dataclasses.replace(
            done, limit_cycle=predict_limit_cycle(config, method=limit_cycle)
        )
    except (ArithmeticError, np.linalg.LinAlgError) as exc:
        field = _extreme_field(config)
        lo, hi = ANALYSIS_RANGE
        if field is None:
            raise ParameterError(
                f"the linear analysis of this design fails in floating point ({exc}); allowed: "
                f"parameters with magnitudes in [{lo:g}, {hi:g}]"
            ) from None
        raise ParameterError(
            f"{field[0]} = {field[1]:g} is out of range for the linear analysis (it overflows "
            f"in floating point); allowed: a magnitude in [{lo:g}, {hi:g}]"
        ) from None


def _analyze(config: Config, *, beta_range: tuple[float, float], Q_beta: Any, Q_z: Any) -> Analysis:
    # In the order of the JSON: the first quantity beyond floating point is the one reported.
    passive = config.controller.kind == "passive"
    poles = tuple(closed_loop_poles(config))
    coefficients = gs_coefficients(config)
    routh = gs_routh(config)
    Az = a_z(config)
    A_beta, B_beta = error_dynamics(config)
    t1 = theorem1(config, Q_beta=Q_beta, Q_z=Q_z, beta_range=beta_range)
    stable = max(p.value.real for p in poles) < 0.0
    paper = config.with_values("controller", kind="paper")
    return Analysis(
        config=config,
        poles=poles,
        gs_coefficients=coefficients,
        gs_poles=np.asarray(gs_poles(config)),
        routh_hurwitz=routh,
        a_z=Az,
        a_z_hurwitz=is_hurwitz(Az),
        a_z_eigenvalues=np.linalg.eigvals(Az),
        A_beta=A_beta,
        B_beta=B_beta,
        B_beta_eigenvalues=np.linalg.eigvals(B_beta),
        theorem1=t1,
        margins=None if passive else stability_margins(config),
        stability_boundaries=None if not stable or passive else stability_boundaries(config),
        plant_poles=np.asarray(plant_model(config).poles()),
        controller_poles=np.asarray(controller_model(paper).poles()),
    )

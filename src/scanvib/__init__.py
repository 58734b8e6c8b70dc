"""scanvib: oscillation suppression for contact-scanning probes.

Model, controller and simulator of Wang, Shu and Wang, "Research on
Oscillation Suppression Control Method for Contact Scanning Motion",
Processes 12 (2024) 2757.

The public API is what ``from scanvib import ...`` offers (:data:`__all__`):
the library form of every command, taking Python values, writing no file
unless asked to, and raising :class:`ScanvibError` subclasses whose messages
name fields (``controller.beta``) and arguments (``u_max``), never
command-line flags. Each name is imported from its room on first use, so
``import scanvib`` stays light.

=====================  ==========================================================
configuration          :class:`Config`, :data:`PRESETS`, :func:`load_config`
simulation             :func:`simulate`, :func:`simulate_many`,
                       :func:`compute_metrics`, :class:`SimulationResult`
sampled controller     :func:`design_discrete`, :class:`Controller`
analysis               :func:`analyze` → :class:`Analysis`
design search          :func:`tune` → :class:`TuneResult`, :func:`design_config`
                       (``scanvib design``'s rig controller for a rig)
long-scan suite        :func:`suite_base`, :func:`load_suite`
rig                    :func:`read_log`, :func:`identify`
C export               :func:`export_c`
errors                 :class:`ScanvibError` and its subclasses
=====================  ==========================================================

Examples
--------
>>> import scanvib
>>> config = scanvib.load_config(
...     overrides={"simulation.duration": 1.0, "simulation.window_start": 0.5})
>>> metrics = scanvib.compute_metrics(scanvib.simulate(config))
>>> abs(metrics["speed_error_final"]) < 0.01 * config.reference.speed  # within 1 % of V_d
True
>>> analysis = scanvib.analyze(config)
>>> analysis.stable, round(analysis.max_real_part, 2)  # 1/s
(True, -7.06)
>>> scanvib.load_config(overrides={"controller.beta": 0})
Traceback (most recent call last):
...
scanvib.errors.ParameterError: controller.beta = 0.0 is out of range; allowed: a finite number > 0
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from scanvib.kernel_cache import use_source_keyed_numba_cache
from scanvib.version import __version__

use_source_keyed_numba_cache()

# ``scanvib.identify`` is the function (:func:`scanvib.identify.pipeline.identify`), not the
# room of the same name: Python binds a subpackage's name on its parent once, at its first
# import, so the room is imported here, before the name is given back to the function. Reach
# the room's modules with ``from scanvib.identify import logs`` or
# ``from scanvib.identify.logs import read_log``.
importlib.import_module("scanvib.identify")
del globals()["identify"]

#: Public name → the module that defines it (imported on first use).
_SOURCES = {
    "Config": "scanvib.config.params",
    "PRESETS": "scanvib.config.params",
    "load_config": "scanvib.config.sources",
    "simulate": "scanvib.sim.simulate",
    "simulate_many": "scanvib.sim.batch",
    "compute_metrics": "scanvib.sim.metrics",
    "SimulationResult": "scanvib.sim.results",
    "Controller": "scanvib.discrete.controller",
    "design_discrete": "scanvib.discrete.sampled",
    "analyze": "scanvib.analysis.report",
    "Analysis": "scanvib.analysis.report",
    "tune": "scanvib.tuning.tune",
    "TuneResult": "scanvib.tuning.tune",
    "design_config": "scanvib.tuning.design",
    "suite_base": "scanvib.suite",
    "load_suite": "scanvib.suite",
    "identify": "scanvib.identify.pipeline",
    "read_log": "scanvib.identify.logs",
    "export_c": "scanvib.export.c",
    "ScanvibError": "scanvib.errors",
    "ParameterError": "scanvib.errors",
    "ConfigError": "scanvib.errors",
    "OutputError": "scanvib.errors",
    "SimulationError": "scanvib.errors",
    "RunFailedError": "scanvib.errors",
    "RunRefusedError": "scanvib.errors",
    "WriteError": "scanvib.errors",
}

__all__ = [
    "PRESETS",
    "Analysis",
    "Config",
    "ConfigError",
    "Controller",
    "OutputError",
    "ParameterError",
    "RunFailedError",
    "RunRefusedError",
    "ScanvibError",
    "SimulationError",
    "SimulationResult",
    "TuneResult",
    "WriteError",
    "__version__",
    "analyze",
    "compute_metrics",
    "design_config",
    "design_discrete",
    "export_c",
    "identify",
    "load_config",
    "load_suite",
    "read_log",
    "simulate",
    "simulate_many",
    "suite_base",
    "tune",
]


def __getattr__(name: str) -> Any:
    """Import a public name from its module on first use (PEP 562)."""
    source = _SOURCES.get(name)
    if source is None:
        raise AttributeError(f"module 'scanvib' has no attribute {name!r}")
    value = getattr(importlib.import_module(source), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


if TYPE_CHECKING:  # the names as static tools see them
    from scanvib.analysis.report import Analysis, analyze
    from scanvib.config.params import PRESETS, Config
    from scanvib.config.sources import load_config
    from scanvib.discrete.controller import Controller
    from scanvib.discrete.sampled import design_discrete
    from scanvib.errors import (
        ConfigError,
        OutputError,
        ParameterError,
        RunFailedError,
        RunRefusedError,
        ScanvibError,
        SimulationError,
        WriteError,
    )
    from scanvib.export.c import export_c
    from scanvib.identify.logs import read_log
    from scanvib.identify.pipeline import identify
    from scanvib.sim.batch import simulate_many
    from scanvib.sim.metrics import compute_metrics
    from scanvib.sim.results import SimulationResult
    from scanvib.sim.simulate import simulate
    from scanvib.suite import load_suite, suite_base
    from scanvib.tuning.design import design_config
    from scanvib.tuning.tune import TuneResult, tune

"""The result of one simulation: the sampled trajectory and what the controller saw."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scanvib.config.params import Config
from scanvib.model.loop import COLUMNS

__all__ = ["SimulationResult"]


@dataclass(frozen=True)
class SimulationResult:
    """Output of one simulation.

    Attributes
    ----------
    config : Config
        The configuration that produced it.
    data : numpy.ndarray
        Shape (n_samples, 12); columns are :data:`scanvib.model.loop.COLUMNS`, SI units.
    fault : numpy.ndarray or None
        Sampled controller only: 1 where the sensor-fault fallback was active.
    samples : numpy.ndarray or None
        Sampled controller only: per sample, the raw readings the controller
        got and its output (:data:`scanvib.sim.hybrid.SAMPLE_COLUMNS`).

    Examples
    --------
    >>> import numpy as np
    >>> from scanvib.config.params import PRESETS
    >>> rows = np.zeros((3, len(COLUMNS)))
    >>> rows[:, 0] = [0.0, 0.1, 0.2]
    >>> result = SimulationResult(config=PRESETS["paper"], data=rows)
    >>> result.t, result["rel_acc"].shape
    (array([0. , 0.1, 0.2]), (3,))
    """

    config: Config
    data: np.ndarray
    fault: np.ndarray | None = None
    samples: np.ndarray | None = None

    def __getitem__(self, name: str) -> np.ndarray:
        """A column by name, e.g. ``result["rel_acc"]``."""
        return self.data[:, COLUMNS.index(name)]

    @property
    def t(self) -> np.ndarray:
        """Sample times, in s."""
        return self.data[:, 0]

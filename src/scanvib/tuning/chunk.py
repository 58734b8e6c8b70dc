"""One chunk of a sweep: its runs simulated in one batch, as plain data.

:func:`compute_chunk` runs in-process (:mod:`scanvib.tuning.sweep`) or as a Dask task
(:mod:`scanvib.tuning.executors`), so both import it from here.
"""

from __future__ import annotations

import math
from typing import Any

from scanvib.config.runs import RunTable
from scanvib.config.sources import split_key
from scanvib.sim.batch import simulate_many
from scanvib.sim.metrics import METRIC_NAMES

__all__ = ["FAILURE_COLUMN", "STATUS_COLUMN", "compute_chunk", "failure_reasons"]

#: Time of a run's failure (divergence or another reason), s; NaN if it finished.
STATUS_COLUMN = "diverged_at"
#: Why a run failed (empty: it finished).
FAILURE_COLUMN = "failure"


def compute_chunk(base: Any, columns: dict[str, list[Any]], parallel: bool = True) -> dict:
    """Simulate one chunk: its varied values (as stored) then every metric.

    Runs in-process or as a Dask task, so it takes and returns plain data.
    """
    table = RunTable(base, columns)
    configs = table.configs()
    result = simulate_many(configs, parallel=parallel)
    out: dict[str, Any] = {}
    for key in table.keys:
        section, name = split_key(key)
        out[key] = [getattr(getattr(c, section), name) for c in configs]
    for j, name in enumerate(METRIC_NAMES):
        out[name] = result.metrics[:, j].copy()
    out[STATUS_COLUMN] = result.diverged_at.copy()
    out[FAILURE_COLUMN] = failure_reasons(result)
    return out


def failure_reasons(result: Any) -> list[str]:
    """Why each run of a batch result failed (``""``: it finished).

    Uses the per-run reasons of the batch result when it has them (its
    ``failure`` list), else ``"diverged"`` for each run with a finite
    ``diverged_at``. A reason is one line; commas are kept (CSV quotes them).
    """
    n = len(result.diverged_at)
    given = getattr(result, "failure", None)
    reasons = []
    for i in range(n):
        text = given[i] if given is not None else None
        if not text:
            text = "diverged" if math.isfinite(float(result.diverged_at[i])) else ""
        reasons.append(" ".join(str(text).split()))
    return reasons

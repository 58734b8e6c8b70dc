"""Fixtures of the io room's tests."""

from __future__ import annotations

import warnings
from collections.abc import Iterator

import matplotlib.pyplot as plt
import pytest

from scanvib.io import figures, files


@pytest.fixture
def drawn(monkeypatch: pytest.MonkeyPatch) -> Iterator[list[plt.Figure]]:
    """The figures the plot functions close, kept open for the test (closed after it)."""
    closed: list[plt.Figure] = []
    real_close = plt.close
    monkeypatch.setattr(figures.plt, "close", closed.append)
    files.reset()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a raw matplotlib warning is a defect of the figure
        yield closed
    for fig in closed:
        real_close(fig)
    files.reset()

"""Progress bars (scanvib.io.progress): what they count and in which unit."""

from __future__ import annotations

import io

from scanvib.io.progress import progress_bar, steps


def test_a_bar_counts_runs_unless_told_otherwise() -> None:
    buffer = io.StringIO()
    with progress_bar(3, "sweep", enabled=True, file=buffer, leave=True) as bar:
        bar.update(3)
    assert "3/3" in buffer.getvalue() and "run/s" in buffer.getvalue()
    buffer = io.StringIO()
    with progress_bar(2, "tune", enabled=True, unit="design", file=buffer, leave=True) as bar:
        bar.update(2)
    assert "design/s" in buffer.getvalue() and "run/s" not in buffer.getvalue()


def test_a_resumed_bar_starts_at_the_steps_already_done() -> None:
    buffer = io.StringIO()
    with progress_bar(10, "sweep", enabled=True, initial=4, file=buffer, leave=True) as bar:
        assert bar.n == 4
        bar.update(1)
    assert "5/10" in buffer.getvalue()


def test_each_finished_step_counts_one_unless_told() -> None:
    with steps(5, "study", True) as job:  # drawn (on stderr): a disabled bar counts nothing
        job.done()
        assert job.bar is not None and job.bar.n == 1
        job.done(3)
        assert job.bar.n == 4
